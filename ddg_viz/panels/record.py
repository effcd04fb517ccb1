"""Record: write a .rrd of what is on screen, through ``ddg.record`` once that exists."""

from __future__ import annotations

from pathlib import Path

from ddg.errors import DdgError
from ddg_viz.panels._base import Panel


class RecordPanel(Panel):
    key, title = "record", "Record"

    def build(self) -> None:
        self.gui_path = self.gui.add_text("File (.rrd)", "ddg-viz.rrd")
        self.gui_record = self.gui.add_button("Record")
        self.gui_record.on_click(lambda _e: self.s.guard("Record", self.record))

    def record(self) -> Path:
        try:
            from ddg.record import record_scene  # type: ignore[import-not-found]
        except ImportError as exc:
            raise DdgError(
                "recording needs ddg.record (the rerun issue), not in this build"
            ) from exc
        s = self.s
        if s.bundle is None:
            raise DdgError("open a scene first")
        name = Path(self.gui_path.value).name  # no path from the browser leaves the cwd
        if not name.endswith(".rrd"):
            raise DdgError(f"{name!r} must end in .rrd")
        out = Path.cwd() / name
        record_scene(out, s.app.require_dataset(), s.bundle.scene_id, view_id=s.view_id)
        s.notify("Record", f"wrote {out}")
        return out
