"""Where ``ddg-viz`` looks when it is given no arguments (one place, so the lead can move them)."""

from __future__ import annotations

from pathlib import Path

REPO_ROOT = Path(__file__).resolve().parent.parent

DEMO_DATA = REPO_ROOT / "data" / "demo"
"""The bundled demo store (``ddg-viz`` with no ``--data``)."""

EM_CHECKPOINTS = REPO_ROOT / "ddg" / "em" / "checkpoints"
"""Shipped EM checkpoints (``ddg-viz`` with no ``--em``; the same as ddg.em.SHIPPED_DIR)."""

LAYOUTS = REPO_ROOT / "layouts"
DEFAULT_LAYOUT = "browse"
HOST = "127.0.0.1"
PORT = 8080
HAND = "dlr2"

RECORD_DIR = "recordings"
"""The Record workspace's folder under the working directory (``ddg-viz --record-dir``)."""

PANEL_WIDTH = 500
"""Pixels of the docked control panel: room for the Browse table and the Compare ranks."""
PANEL_WIDTH_NARROW = 400
"""The panel in a window narrower than 1200 px, so the canvas keeps most of the width."""

TOP_K = 10
"""Candidate hands drawn by default (the paper's per-type count)."""

PAGE_SIZE = 20
"""Rows per page of the Browse panel's scene and grasp lists."""
