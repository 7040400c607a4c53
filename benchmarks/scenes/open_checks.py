"""The open failures (``check_…`` in tests/test_outsider_scenes.py and tests/test_review17.py,
not collected by pytest): each run for its seeds, its result printed — ``holds`` or the cells
that fail. Exit code 1 while any fails.

    python benchmarks/scenes/open_checks.py
"""

from __future__ import annotations

import inspect
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "tests"))

import test_outsider_scenes
import test_review17


def main() -> int:
    failed = 0
    checks = [(name, fn) for module in (test_outsider_scenes, test_review17)
              for name, fn in sorted(vars(module).items())
              if name.startswith("check_") and callable(fn)]
    for name, fn in checks:
        seeds = (test_outsider_scenes.SEEDS if "seed" in inspect.signature(fn).parameters
                 else (None,))
        for seed in seeds:
            label = name if seed is None else f"{name}[{seed}]"
            try:
                fn() if seed is None else fn(seed)
            except AssertionError as exc:
                failed += 1
                print(f"FAILS  {label}: {str(exc).splitlines()[0]}")
            else:
                print(f"holds  {label}")
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
