"""ddg_viz: the viser app to inspect a ddg store (``ddg-viz``); imports ddg, never the reverse."""

from ddg_viz._layout import Layout, load_layout
from ddg_viz._session import Session
from ddg_viz.app import App, main

__all__ = ["App", "Layout", "Session", "load_layout", "main"]
