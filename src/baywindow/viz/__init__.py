"""Watching a run: a live Foxglove view and MCAP files (``pip install "baywindow[viz]"``).

:class:`LiveView` serves the Foxglove WebSocket protocol while the map builds;
:class:`McapRecorder` writes the same channels, plus ROS 2 messages, to an MCAP file;
:mod:`baywindow.viz.messages` builds the messages. foxglove-sdk is imported when one of them
is used, never on import. docs/live-view.md shows the channels in Foxglove.
"""

from .publisher import LiveView, MapPublisher, McapRecorder, Pacer

__all__ = ["LiveView", "MapPublisher", "McapRecorder", "Pacer"]
