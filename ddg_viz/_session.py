"""Per-browser-client state: the open scene, the view, the candidates and their ranking.

Each connected client gets one :class:`Session`; its panels draw into that client's own GUI
and scene (``client.gui`` / ``client.scene``), so two pages never share a selection. Nothing
here is a module global.
"""

from __future__ import annotations

import logging
import threading
from dataclasses import dataclass, field

import numpy as np

from ddg.errors import DdgError
from ddg.eval import order, ranks
from ddg_viz._layout import Layout
from ddg_viz._scene_data import Candidates, SceneBundle
from ddg_viz._scorers import GM_LIKELIHOOD

log = logging.getLogger("ddg_viz")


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
        from ddg_viz.panels import build_panels

        self.panels = build_panels(self)

    # -- messages ----------------------------------------------------------------------------

    def notify(self, title: str, body: str, error: bool = False) -> None:
        """A notification in this client's page and a line in the server log."""
        self.notices.append(Notice(title, body, error))
        (log.error if error else log.info)("[client %s] %s: %s", self.client_id, title, body)
        try:
            self.api.add_notification(
                title,
                body,
                color="red" if error else "blue",
                auto_close_seconds=None if error else 6.0,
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

    def select_view(self, view_id: int) -> None:
        with self.lock:
            if self.bundle is None or view_id not in self.bundle.view_ids:
                raise DdgError(f"view {view_id} is not a kept view of this scene")
            self.view_id = int(view_id)
            self.panels["scene"].draw_cloud()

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
