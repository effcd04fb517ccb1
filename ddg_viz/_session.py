"""Per-browser-client state: the open scene, the view, the candidates and their ranking.

Each connected client gets one :class:`Session`; its panels draw into that client's own GUI
and scene (``client.gui`` / ``client.scene``), so two pages never share a selection. Nothing
here is a module global.

The page is a header (what you can do here, the current selection, the layout picker) above
one tab per workspace (:data:`WORKSPACES`); the workspace the layout is for comes first, as
viser opens a tab group on its first tab and offers no way to switch tabs from the server.
"""

from __future__ import annotations

import logging
import threading
from dataclasses import dataclass, field

import numpy as np

from ddg.errors import DdgError
from ddg.eval import order, ranks
from ddg_viz import _defaults as D
from ddg_viz._layout import Layout
from ddg_viz._render import configure_lights
from ddg_viz._scene_data import Candidates, SceneBundle
from ddg_viz._scorers import GM_LIKELIHOOD

log = logging.getLogger("ddg_viz")

WORKSPACES = ("Browse", "Scene", "Compare", "Why", "Replay", "Tune", "Teach", "Record")
PANEL_TAB = {
    "browse": "Browse",
    "scene": "Scene",
    "gm": "Scene",
    "compare": "Compare",
    "why": "Why",
    "replay": "Replay",
    "tune": "Tune",
    "teach": "Teach",
    "record": "Record",
}
"""The workspace tab each panel (``Layout.open`` names) draws into."""
MAX_NOTICES = 3
"""Notifications kept on screen; an older one closes when a newer one opens."""
WELCOME = (
    "**ddg-viz** · *Browse* the store's grasps · a *Scene*'s cloud and GM candidates · "
    "*Compare* GM vs EM ranking · *Why* an EM scores a grasp so · *Replay* a trial · "
    "*Tune* a grasp · *Teach* a grasp of your own · *Record* a .rrd.  \n"
    "Select a grasp by clicking its hand in 3D or a row in *Browse*; its trial replays in 3D."
)


class ServerApi:
    """The client-handle surface the sessions use, over a whole ViserServer (tests, scripts)."""

    def __init__(self, server) -> None:
        self.server = server
        self.scene = server.scene
        self.gui = server.gui
        self.camera = None

    def atomic(self):
        return self.server.atomic()

    def add_notification(self, title: str, body: str, **kwargs):
        return None


@dataclass
class Notice:
    title: str
    body: str
    error: bool


@dataclass
class Ranking:
    """The current scorer's scores of the candidates and the orders derived from them."""

    scorer: str = GM_LIKELIHOOD
    scores: np.ndarray | None = None
    em_rank: np.ndarray | None = None
    gm_rank: np.ndarray | None = None
    history: list[str] = field(default_factory=list)


class Session:
    """One client's state and panels; panels call these methods, these refresh the panels."""

    def __init__(self, app, api, layout: Layout, client_id: int = 0) -> None:
        self.app = app
        self.api = api
        self.layout = layout
        self.client_id = client_id
        self.lock = threading.RLock()
        self.notices: list[Notice] = []
        self.bundle: SceneBundle | None = None
        self.view_id: int | None = None
        self.candidates: Candidates | None = None
        self.ranking = Ranking(
            scorer=layout.scorer or getattr(app, "default_scorer", GM_LIKELIHOOD)
        )
        self.selected: int | None = None
        self.events: list[str] = []
        self._notes: list = []
        self._build_page()

    def _build_page(self) -> None:
        """The header, one tab per workspace and the panels, for the current layout."""
        from ddg_viz.panels import build_panels

        configure_lights(self.api.scene)
        gui = self.api.gui
        self.gui_header = gui.add_markdown(WELCOME)
        self.gui_selection = gui.add_markdown("*No scene open.*")
        names = self.app.layout_names() if hasattr(self.app, "layout_names") else []
        current = self.layout.name if self.layout.name in names else None
        self.gui_layout = gui.add_dropdown(
            "Layout",
            names or [self.layout.name],
            initial_value=current or (names[0] if names else self.layout.name),
            hint="viewer presets from layouts/: open workspace, layers, colours, camera",
        )
        self.gui_layout.on_update(self._on_layout)
        self.gui_tabs = gui.add_tab_group()
        first = [PANEL_TAB[k] for k in self.layout.open if k in PANEL_TAB]
        order = list(dict.fromkeys([*first, *WORKSPACES]))
        self.tabs = {name: self.gui_tabs.add_tab(name) for name in order}
        self.panels = build_panels(self)

    def tab(self, name: str):
        """The tab handle of a workspace (a context manager for adding widgets)."""
        return self.tabs[name]

    def _on_layout(self, event) -> None:
        if event.client is None or self.gui_layout.value == self.layout.name:
            return
        self.guard("Layout", self.apply_layout, self.gui_layout.value)

    def apply_layout(self, name: str) -> None:
        """Rebuild this page for another layout, keeping the open scene, view and grasp."""
        from ddg_viz._layout import load_layout

        layout = load_layout(name)
        with self.lock:
            scene_id = self.bundle.scene_id if self.bundle is not None else None
            view, grasp = self.view_id, self.selected_grasp_id()
            for p in self.panels.values():
                p.close()
            self.gui_header.remove()
            self.gui_selection.remove()
            self.gui_layout.remove()
            self.gui_tabs.remove()
            self.api.scene.reset()
            self.layout = layout
            self.ranking = Ranking(scorer=layout.scorer or self.ranking.scorer)
            self.bundle, self.candidates, self.selected = None, None, None
            self._build_page()
            self.events.append(f"layout {layout.name}")
            if scene_id is not None:
                self.open_scene(scene_id)
                if view is not None and view in self.bundle.view_ids:
                    self.select_view(view)
                if grasp is not None:
                    self.open_grasp(grasp)

    # -- messages ----------------------------------------------------------------------------

    def notify(self, title: str, body: str, error: bool = False) -> None:
        """A notification in this client's page and a line in the server log."""
        self.notices.append(Notice(title, body, error))
        (log.error if error else log.info)("[client %s] %s: %s", self.client_id, title, body)
        try:
            while len(self._notes) >= MAX_NOTICES:  # the oldest closes: they never pile up
                old = self._notes.pop(0)
                if old is not None:
                    old.remove()
            self._notes.append(
                self.api.add_notification(
                    title,
                    body,
                    color="red" if error else "blue",
                    auto_close_seconds=20.0 if error else 6.0,
                )
            )
        except Exception:  # noqa: BLE001 - a closed page must not take the callback down
            log.debug("notification to client %s failed", self.client_id)

    def guard(self, what: str, fn, *args, **kwargs):
        """Run ``fn``; any error becomes a notification and a log line, never a crash."""
        try:
            return fn(*args, **kwargs)
        except DdgError as exc:
            self.notify(f"{what} failed", str(exc), error=True)
        except Exception as exc:  # noqa: BLE001 - the server keeps running whatever happens
            log.exception("%s failed", what)
            self.notify(f"{what} failed", f"{type(exc).__name__}: {exc}", error=True)
        return None

    # -- selection ---------------------------------------------------------------------------

    def open_scene(self, scene_id: str) -> None:
        """Load a scene (shared cache) and draw every layer for this client."""
        ds = self.app.require_dataset()
        with self.lock:
            bundle = self.app.bundles.get(ds, scene_id)
            self.bundle = bundle
            self.view_id = bundle.view_ids[0] if bundle.view_ids else None
            self.selected = None
            self.events.append(f"open {scene_id}")
            self.set_candidates(bundle.candidates, redraw=False)
            with self.api.atomic():
                for p in self.panels.values():
                    p.on_scene()
            self.frame_camera()
            self.show_selection()

    def frame_camera(self, extent: tuple | None = None) -> None:
        """Point this page's camera at the object from the layout's viewing direction, so the
        object fills about half of the canvas left of the docked panel (the panel floats over
        the canvas's right side; a narrow window gets a narrower panel). ``extent`` (centre,
        radius) frames another object instead (the Teach workspace's library object)."""
        cam = getattr(self.api, "camera", None)
        if cam is None or (self.bundle is None and extent is None):
            return
        if cam.update_timestamp == 0.0:  # the page has not reported its camera yet: a camera
            if not getattr(self, "_frame_pending", False):  # set now would be overwritten
                self._frame_pending = True

                def first(_cam) -> None:
                    if self._frame_pending:
                        self._frame_pending = False
                        self.guard("Camera", self.frame_camera, extent)

                cam.on_update(first)
            return
        width, aspect, fov = 1440.0, 1.6, np.deg2rad(50.0)
        try:  # known once the page has reported its canvas
            width, aspect, fov = float(cam.image_width), float(cam.aspect), float(cam.fov)
        except (AssertionError, AttributeError, ZeroDivisionError):
            pass
        panel = D.PANEL_WIDTH if width >= 1200 else D.PANEL_WIDTH_NARROW
        try:
            self.api.gui.main_panel.set_width(panel)
        except AttributeError:
            pass
        centre, radius = extent if extent is not None else self.bundle.object_extent()
        visible = max(width - panel - 20, width * 0.3) / width  # canvas share left of panel
        tan_v = np.tan(fov / 2)
        tan_h = tan_v * aspect
        dist = max(2.2 * radius / tan_v, 2.0 * radius / (tan_h * visible), 0.15)
        lay = self.layout
        d = np.asarray(lay.camera_position, np.float64) - np.asarray(lay.camera_look_at)
        d = d / max(float(np.linalg.norm(d)), 1e-9)
        right = np.cross(-d, [0.0, 0.0, 1.0])
        right /= max(float(np.linalg.norm(right)), 1e-9)
        ndc = visible - 1.0  # where the visible region's centre is, in [-1, 1] canvas x
        look = centre - right * ndc * dist * tan_h
        with self.api.atomic():  # viser moves look_at with position: position first
            cam.position = tuple(look + d * dist)
            cam.look_at = tuple(look)

    def selected_grasp_id(self) -> int | None:
        """The store id of the selected candidate (None: none selected, or a live proposal)."""
        if self.selected is None or self.candidates is None:
            return None
        gid = int(self.candidates.grasp_id[self.selected])
        return gid if gid >= 0 else None

    def open_grasp(self, grasp_id: int, play: bool = False) -> int:
        """Open a stored grasp's scene (if not open), select it, optionally play its trial;
        returns the candidate index."""
        ds = self.app.require_dataset()
        with self.lock:
            ids = None if self.candidates is None else [int(i) for i in self.candidates.grasp_id]
            if ids is None or int(grasp_id) not in ids:
                t = ds.grasps(f"grasp_id = {int(grasp_id)}", ["scene_id"], limit=1)
                if t.num_rows == 0:
                    raise DdgError(f"no grasp {grasp_id} in the store")
                self.open_scene(t.column("scene_id")[0].as_py())
                ids = [int(i) for i in self.candidates.grasp_id]
            if int(grasp_id) not in ids:
                raise DdgError(f"grasp {grasp_id} is in the index but not in its scene's arrays")
            i = ids.index(int(grasp_id))
            self.select_candidate(i)
        if play:
            replay = self.panels.get("replay")
            if replay is not None and replay.recording is not None:
                self.guard("Play", replay.play)
        return i

    def state(self) -> dict:
        """What this page shows, enough to resume it after a reload (``resume``)."""
        browse = self.panels.get("browse")
        return {
            "layout": self.layout.name,
            "scene_id": self.bundle.scene_id if self.bundle is not None else None,
            "view_id": self.view_id,
            "grasp_id": self.selected_grasp_id(),
            "scorer": self.ranking.scorer,
            "filters": dict(getattr(browse, "filters", {}) or {}),
        }

    def resume(self, state: dict) -> None:
        """Open what :meth:`state` described (a reload lands where the page was)."""
        browse = self.panels.get("browse")
        if browse is not None and state.get("filters") and hasattr(browse, "set_filters"):
            browse.set_filters(state["filters"])
        if state.get("scorer") in self.app.scorer_names():
            self.ranking.scorer = state["scorer"]
        self.open_scene(state["scene_id"])
        if state.get("view_id") in (self.bundle.view_ids if self.bundle else []):
            self.select_view(int(state["view_id"]))
        if state.get("grasp_id") is not None:
            self.open_grasp(int(state["grasp_id"]))
        self.notify("Resumed", f"where the last page left off: scene {state['scene_id']}")

    def show_selection(self) -> None:
        """The header's one-line summary of what this page shows now."""
        b, c = self.bundle, self.candidates
        if b is None:
            self.gui_selection.content = "*No scene open.*"
            return
        parts = [f"scene `{b.scene_id}` ({b.row['class']})", f"view {self.view_id}"]
        if c is not None:
            parts.append(f"{len(c)} candidates ({c.source}) · ranked by **{self.ranking.scorer}**")
        i = self.selected
        if i is not None and c is not None:
            out = c.outcome[i] or "unsimulated"
            gid = int(c.grasp_id[i])
            name = f"grasp {gid}" if gid >= 0 else "proposal"
            parts.append(f"selected **#{i}** ({name}, {c.type_name(i)}, {out})")
        self.gui_selection.content = " · ".join(parts)

    def select_view(self, view_id: int) -> None:
        with self.lock:
            if self.bundle is None or view_id not in self.bundle.view_ids:
                raise DdgError(f"view {view_id} is not a kept view of this scene")
            self.view_id = int(view_id)
            self.events.append(f"view {view_id}")
            for p in self.panels.values():
                p.on_view()
            self.show_selection()

    def set_candidates(self, cands: Candidates, redraw: bool = True) -> None:
        with self.lock:
            self.candidates = cands
            self.selected = None
            self.rerank(self.ranking.scorer, redraw=redraw, fallback=True)

    def rerank(self, scorer_name: str, redraw: bool = True, fallback: bool = False) -> None:
        """Score the candidates with a scorer by name; live, about a millisecond for GM."""
        with self.lock:
            c = self.candidates
            if c is None or self.bundle is None:
                self.ranking.scorer = scorer_name
                return
            try:
                scorer = self.app.scorer(scorer_name)
                scores = np.asarray(scorer.score(self.bundle, c), np.float64)
            except DdgError:
                if not fallback:
                    raise
                scorer_name, scores = GM_LIKELIHOOD, np.asarray(c.likelihood, np.float64)
            if scores.shape != (len(c),):
                raise DdgError(f"scorer {scorer_name} gave {scores.shape} scores for {len(c)}")
            self.ranking = Ranking(
                scorer=scorer_name,
                scores=scores,
                em_rank=ranks(scores),
                gm_rank=ranks(c.likelihood),
                history=[*self.ranking.history, scorer_name],
            )
            self.events.append(f"rank {scorer_name}")
            if redraw:
                with self.api.atomic():
                    for p in self.panels.values():
                        p.on_rank()
                self.show_selection()

    def top(self, k: int | None = None) -> np.ndarray:
        """Indices of the top-k candidates under the current ranking."""
        if self.candidates is None or self.ranking.scores is None:
            return np.zeros(0, np.int64)
        k = self.layout.top_k if k is None else k
        return order(self.ranking.scores)[:k]

    def select_candidate(self, i: int) -> None:
        with self.lock:
            if self.candidates is None or not 0 <= int(i) < len(self.candidates):
                raise DdgError(f"no candidate {i}")
            self.selected = int(i)
            self.events.append(f"select {i}")
            for p in self.panels.values():
                p.on_select()
            self.show_selection()

    def candidate_facts(self, i: int) -> dict:
        c, r = self.candidates, self.ranking
        is_em = self.app.scorer(r.scorer).is_em if r.scorer in self.app.scorer_names() else False
        return {
            "type": c.type_name(i),
            "likelihood": float(c.likelihood[i]),
            "gm_rank": int(r.gm_rank[i]),
            "em_score": float(r.scores[i]) if is_em else None,
            "em_rank": int(r.em_rank[i]) if is_em else None,
            "outcome": c.outcome[i],
            "cause": c.cause[i],
            "grasp_id": int(c.grasp_id[i]),
        }

    def close(self) -> None:
        for p in self.panels.values():
            p.close()
