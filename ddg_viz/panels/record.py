"""Record: write a .rrd of what is on screen (the scene, its view, the top-k candidates shown and
their trials) through ``ddg.record``, laid out by the rerun blueprint in ``layouts/``."""

from __future__ import annotations

from pathlib import Path

from ddg.errors import DdgError
from ddg_viz.panels._base import Panel


class RecordPanel(Panel):
    key, title, tab = "record", "Record", "Record"

    def build(self) -> None:
        self.gui_path = self.gui.add_text("File (.rrd)", "ddg-viz.rrd")
        self.gui_record = self.gui.add_button("Record")
        self.gui_record.on_click(lambda _e: self.s.guard("Record", self.record))

    def record(self) -> Path:
        from ddg.record import record_scene

        s = self.s
        if s.bundle is None:
            raise DdgError("open a scene first")
        name = Path(self.gui_path.value).name  # no path from the browser leaves the cwd
        if not name.endswith(".rrd"):
            raise DdgError(f"{name!r} must end in .rrd")
        out = Path.cwd() / name
        summary = record_scene(out, s.app.require_dataset(), s.bundle.scene_id,
                               grasps=f"top:{int(s.layout.top_k)}", view_id=s.view_id)  # fmt: skip
        s.notify("Record", f"wrote {out} ({summary.n_candidates} candidates, {summary.n_trials} "
                           "trials)")  # fmt: skip
        s.events.append(f"record {out.name}")
        return out
