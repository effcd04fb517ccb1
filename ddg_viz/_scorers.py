"""Rankers of a scene's candidates: GM likelihood, stored EM columns, EM checkpoints.

A scorer maps a scene's candidates to (M,) scores, higher = better; EM scores are success
probabilities. A checkpoint scorer also carries its ``ddg.em.EMRanker``, which the Tune panel
hands to ``ddg.opt``.
"""

from __future__ import annotations

import threading
from collections import OrderedDict
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ddg.errors import DdgError

GM_LIKELIHOOD = "GM likelihood"
FEATURE_CACHE = 160
"""Views whose EM image features a checkpoint scorer keeps (the demo store's 8 scenes × 20)."""


@dataclass(frozen=True)
class Scorer:
    """A named ranking function ``score(bundle, candidates) -> (M,) float``."""

    name: str
    score: Callable
    is_em: bool = True
    ranker: object | None = None
    """The ``ddg.em.EMRanker`` of a checkpoint (None for GM and stored columns): tuning needs it."""
    lock: threading.Lock = field(default_factory=threading.Lock, compare=False, repr=False)
    cache: OrderedDict = field(default_factory=OrderedDict, compare=False, repr=False)
    """ViewFeatures by (scene id, view id), most recent last: an image pass is the slow part."""
    members: tuple[str, ...] = ()
    """An ensemble's member scorers, by name (their scores, once known, give its own)."""
    combine: str = "logit"
    """How an ensemble joins its members' probabilities (``ddg.eval.ensemble_probability``)."""

    @property
    def tunable(self) -> bool:
        return self.ranker is not None

    def features(self, bundle, view_id: int):
        """The ranker's ``ViewFeatures`` of one view, cached. Sessions share the ranker; the lock
        keeps its own one-view cache from handing one page's features to another page's call."""
        if self.ranker is None:
            raise DdgError(f"ranker {self.name!r} is not an EM checkpoint")
        key = (bundle.scene_id, int(view_id))
        with self.lock:
            if key in self.cache:
                self.cache.move_to_end(key)
                return self.cache[key]
            feats = self.ranker.image_features(view_input(self.ranker, bundle, int(view_id)))
            self.cache[key] = feats
            while len(self.cache) > FEATURE_CACHE:
                self.cache.popitem(last=False)
            return feats


def view_input(ranker, bundle, view_id: int):
    """What ``ranker`` reads from one view: the EM image (EM1-EM3) or the cloud (EM-G)."""
    if getattr(ranker, "view_input", "image") == "cloud":
        from ddg.em import EMGInput

        v = bundle.view(view_id)
        return EMGInput(bundle.cloud(view_id), v.T_world_cam, v.intrinsics)
    return bundle.em_image(view_id)


def gm_likelihood() -> Scorer:
    return Scorer(GM_LIKELIHOOD, lambda bundle, cands: np.asarray(cands.likelihood), is_em=False)


def stored_em(column: str) -> Scorer:
    """The EM scores written into the index (``em1``..``em3``) by an earlier evaluation."""

    def score(bundle, cands):
        v = cands.stored_em.get(column)
        if v is None:
            raise DdgError(f"this scene has no stored {column} scores")
        return v

    return Scorer(f"{column} (stored)", score)


def load_checkpoint_scorer(path: Path, hand: str) -> Scorer:
    """A scorer for an EM checkpoint (safetensors + JSON sidecar); HandError for another hand.

    Each candidate is scored on the view it is paired with, in that view's camera frame, from
    the view's stored DDG depth PNG (``ddg.sensing.em_image_from_ddg``) for EM1-EM3, or from
    the view's stored cloud for EM-G, as the EM was trained.
    """
    from ddg.em import load_checkpoint, make_ranker, to_camera_frame

    model, config, _ = load_checkpoint(Path(path), hand=hand)
    ranker = make_ranker(model, config)

    def score(bundle, cands):
        out = np.zeros(len(cands), np.float64)
        for v in np.unique(cands.view_id):  # one image pass per view
            sel = np.flatnonzero(cands.view_id == v)
            feats = scorer.features(bundle, int(v))
            w_cam = to_camera_frame(cands.waypoints[sel], bundle.view(int(v)).T_world_cam)
            out[sel] = ranker.score(feats, w_cam, cands.grasp_type[sel])
        return out

    scorer = Scorer(Path(path).stem, score, ranker=ranker)
    return scorer


def ensemble(members: list[Scorer], combine: str = "logit") -> Scorer:
    """One ranker from several EM scorers: their joint success probability
    (``ddg.eval.ensemble_probability``; the logit mean is the combine chosen on validation
    cases, ``ddg/em/checkpoints/README.md``). Not tunable: GA/SA climb one EM."""
    from ddg.eval import ensemble_probability

    if len(members) < 2:
        raise DdgError(f"an ensemble needs at least two EM rankers; got {len(members)}")

    def score(bundle, cands):
        return ensemble_probability([m.score(bundle, cands) for m in members], combine)

    name = " & ".join(m.name for m in members) + f" ({combine} mean)"
    return Scorer(name, score, members=tuple(m.name for m in members), combine=combine)
