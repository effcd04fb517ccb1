"""Record: write a .rrd of what this page shows — the scene and the shown view, the shown
candidates in the current ranking (scorer, score, GM and EM rank), the tuning iterates when a
tuning ran, the trial the Replay tab holds (the store's hand on the open scene), the Why tab's
saliency when computed — through ``ddg.record.record_arrays``, laid out by the rerun blueprint
in ``layouts/``.

Design choices: files go to one folder (the App's ``record_dir``, else ``recordings/`` under the
server's working directory), named by a bare ``.rrd`` name typed in the page (never a path);
an existing file is never overwritten — the recording gets the next free ``name-N.rrd`` and the
notification names it; the file is also sent to the browser as a download when the page can
take one.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ddg.errors import DdgError
from ddg.eval import order
from ddg_viz._hands import hand
from ddg_viz.panels._base import Panel

DEFAULT_FOLDER = "recordings"


class RecordPanel(Panel):
    key, title, tab = "record", "Record", "Record"

    def build(self) -> None:
        self.gui_intro = self.gui.add_markdown("")
        self.gui_contents = self.gui.add_markdown("*Open a scene to record it.*")
        self.gui_path = self.gui.add_text(
            "File name (.rrd)",
            "ddg-viz.rrd",
            hint="a bare name ending in .rrd (no folder); an existing file is never overwritten",
        )
        self.gui_trials = self.gui.add_checkbox(
            "Stored trials of shown grasps",
            False,
            hint="also record the stored trial of every shown candidate (larger file)",
        )
        self.gui_download = self.gui.add_checkbox(
            "Offer as download", True, hint="send the written file to this browser too"
        )
        self.gui_record = self.gui.add_button("Record")
        self.gui_done = self.gui.add_markdown("")
        self.written: list[Path] = []
        self.summary = None
        self.gui_intro.content = (
            "**Save what this page shows** as a rerun recording (open it with `rerun FILE`). "
            f"Folder: `{self.folder}`"
        )
        self.gui_record.on_click(lambda _e: self.s.guard("Record", self.record))

    @property
    def folder(self) -> Path:
        """Where recordings go: the App's ``record_dir``, else ``./recordings``."""
        d = getattr(self.s.app, "record_dir", None)
        return Path(d) if d is not None else Path.cwd() / DEFAULT_FOLDER

    # -- session hooks: keep "what will be recorded" current ---------------------------------

    def on_scene(self) -> None:
        with self.quiet():
            self.gui_path.value = f"scene-{self.s.bundle.scene_id}.rrd"
        self.gui_done.content = ""
        self.describe()

    def on_view(self) -> None:
        self.describe()

    def on_rank(self) -> None:
        self.describe()

    def on_select(self) -> None:
        self.describe()

    def describe(self) -> str:
        """The page's line saying what :meth:`record` would write now."""
        s = self.s
        if s.bundle is None:
            text = "*Open a scene to record it.*"
        else:
            parts = [
                f"scene `{s.bundle.scene_id}`, view {s.view_id}",
                f"{len(s.top())} shown candidates ranked by **{s.ranking.scorer}**",
            ]
            tune = s.panels.get("tune")
            if tune is not None and getattr(tune, "result", None) is not None:
                parts.append(f"the {tune.result.method.upper()} tuning iterates")
            trial = self._replayed()
            if trial is not None:
                parts.append(f"the replayed trial ({trial.title})")
            if self._why() is not None:
                parts.append("the Why tab's saliency")
            text = "Will record: " + " · ".join(parts)
        self.gui_contents.content = text
        return text

    # -- what is on screen -------------------------------------------------------------------

    def _replayed(self):
        """The trial the Replay tab holds, as a ``ddg.record.ShownTrial`` (None: none)."""
        from ddg.record import ShownTrial

        replay = self.s.panels.get("replay")
        rec = getattr(replay, "recording", None)
        if rec is None or getattr(rec, "n_frames", 0) == 0:
            return None
        if (
            getattr(replay, "rig_hand", self.s.app.hand_name) != self.s.app.hand_name
            or getattr(replay, "trial_object", None) is not None
        ):  # a Teach trial of another hand or object: not this scene's recording
            return None
        title = getattr(replay, "title", "")
        if title:  # a Replay panel that says what it shows (a stored, re-run or tuned trial)
            return ShownTrial(rec, str(title), getattr(replay, "outcome", None),
                              getattr(replay, "cause", None))  # fmt: skip
        c, i = self.s.candidates, getattr(replay, "grasp", None)
        if c is None or i is None or not 0 <= int(i) < len(c):
            return ShownTrial(rec, "replayed trial")
        resim = getattr(replay, "resim", None)
        if isinstance(resim, dict) and resim.get("outcome"):
            outcome, cause, how = resim["outcome"], resim.get("cause"), "re-simulated "
        else:
            outcome, cause, how = c.outcome[int(i)], c.cause[int(i)], ""
        gid = int(c.grasp_id[int(i)])
        name = f"grasp {gid}" if gid >= 0 else f"candidate {int(i)}"
        return ShownTrial(rec, f"{how}{name}", outcome, cause)

    def _why(self):
        """The Why tab's saliency of a shown candidate as a ``ddg.record.ShownWhy`` (or None)."""
        from ddg.record import ShownWhy

        why, b = self.s.panels.get("why"), self.s.bundle
        r = getattr(why, "result", None)
        if r is None or b is None:
            return None
        occ, v = r["occlusion"], r["view_id"]
        cloud = b.cloud(v) if occ is not None and occ.point_values() is not None else None
        return ShownWhy(r["saliency"], occ, b.view(v).T_world_cam, cloud)

    def _arrays(self) -> dict:
        """Keyword arguments of ``ddg.record.record_arrays`` for what the page shows."""
        from ddg.record import ShownTrial, ShownTuning, rank_name

        s = self.s
        b, c, r = s.bundle, s.candidates, s.ranking
        shown = np.asarray(s.top(), np.int64)
        is_em = r.scorer in s.app.scorer_names() and s.app.scorer(r.scorer).is_em
        extra = {
            "grasp_id": [int(c.grasp_id[i]) for i in shown],
            "grasp_type_name": [c.type_name(i) for i in shown],
            "likelihood": [float(c.likelihood[i]) for i in shown],
            "gm_rank": [int(r.gm_rank[i]) for i in shown],
            "outcome": [c.outcome[i] for i in shown],
            "view_id": [int(c.view_id[i]) for i in shown],
            "selected": [bool(s.selected == i) for i in shown],
        }
        if is_em:  # never None: rerun types a field once per process ("none" made it a string)
            extra["em_rank"] = [int(r.em_rank[i]) for i in shown]
        full = order(r.scores)
        tunings = []
        tune = s.panels.get("tune")
        if tune is not None and getattr(tune, "result", None) is not None:
            T = b.view(tune.view_id).T_world_cam
            tunings.append(ShownTuning(tune.result, T))
        trials = []
        replayed = self._replayed()
        if replayed is not None:
            trials.append(replayed)
        if self.gui_trials.value:
            ds = s.app.require_dataset()
            for k, i in enumerate(shown):
                gid = int(c.grasp_id[i])
                rec = ds.grasp_arrays(gid)["recording"] if gid >= 0 else None
                if rec is not None and rec.n_frames:
                    trials.append(ShownTrial(rec, f"grasp {gid}", c.outcome[i], c.cause[i],
                                             name=rank_name(k, len(shown))))  # fmt: skip
        vids = b.view_ids
        return {
            "scene_id": b.scene_id,
            "hand": hand(s.app.hand_name),
            "T_world_object": b.scene.T_world_object,
            "object_mesh": b.object_mesh_local,
            "views": b.views,
            "depth": np.stack([b.depth_image(v) for v in vids]) if vids else None,
            "clouds": [b.cloud(v) for v in vids],
            "view_id": s.view_id,
            "waypoints": c.waypoints[shown],
            "scores": np.asarray(r.scores, np.float64)[shown],
            "ranker": r.scorer,
            "extra": extra,
            "ranking_scores": np.asarray(r.scores, np.float64)[full],
            "ranking_outcomes": [c.outcome[i] for i in full],
            "tunings": tunings,
            "trials": trials,
            "why": self._why(),
        }

    def record(self) -> Path:
        """Write the page's content to a new file in :attr:`folder`; returns its path."""
        from ddg.record import record_arrays, rrd_file_name, unused_path

        s = self.s
        if s.bundle is None or s.candidates is None:
            raise DdgError("open a scene first")
        name = rrd_file_name(self.gui_path.value)
        with s.lock:
            kwargs = self._arrays()
        out = unused_path(self.folder, name)
        try:
            summary = record_arrays(out, **kwargs)
        except BaseException:
            out.unlink(missing_ok=True)
            raise
        self.summary = summary
        self.written.append(out)
        renamed = ""
        if out.name != name:
            renamed = f" ({name} already existed, so it was not overwritten)"
        what = [f"{summary.n_candidates} candidates ranked by {summary.ranker}"]
        if summary.n_tunings:
            what.append(f"{summary.n_tunings} tuning run")
        if summary.n_trials:
            what.append(f"{summary.n_trials} trial" + ("s" if summary.n_trials > 1 else ""))
        size = f"{summary.bytes / 1e6:.1f} MB"
        body = f"wrote {out.name}{renamed} in {out.parent}: {', '.join(what)}, {size}"
        sent = ""
        if self.gui_download.value and hasattr(s.api, "send_file_download"):
            s.api.send_file_download(out.name, out.read_bytes())
            sent = " · sent to this browser as a download"
        s.notify("Record", body + sent)
        self.gui_done.content = f"Wrote `{out}`{renamed} — {', '.join(what)}, {size}{sent}."
        s.events.append(f"record {out.name}")
        return out
