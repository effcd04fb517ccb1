"""The app's panels, one small class each, built per client session in display order."""

from __future__ import annotations

from ddg_viz.panels._base import Panel
from ddg_viz.panels.browse import BrowsePanel
from ddg_viz.panels.compare import ComparePanel
from ddg_viz.panels.gm import GMPanel
from ddg_viz.panels.record import RecordPanel
from ddg_viz.panels.replay import ReplayPanel
from ddg_viz.panels.scene import ScenePanel
from ddg_viz.panels.teach import TeachPanel
from ddg_viz.panels.tune import TunePanel
from ddg_viz.panels.why import WhyPanel

PANEL_CLASSES = (
    BrowsePanel,
    ScenePanel,
    GMPanel,
    ComparePanel,
    WhyPanel,
    ReplayPanel,
    TunePanel,
    TeachPanel,
    RecordPanel,
)

__all__ = [
    "PANEL_CLASSES",
    "BrowsePanel",
    "ComparePanel",
    "GMPanel",
    "Panel",
    "RecordPanel",
    "ReplayPanel",
    "ScenePanel",
    "TeachPanel",
    "TunePanel",
    "WhyPanel",
    "build_panels",
]


def build_panels(session) -> dict[str, Panel]:
    return {cls.key: cls(session) for cls in PANEL_CLASSES}
