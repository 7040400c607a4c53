"""The asv suite of baywindow: ``asv run --python=same --quick`` on the working tree."""
