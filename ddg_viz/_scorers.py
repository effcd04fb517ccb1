"""Rankers of a scene's candidates: GM likelihood, stored EM columns, EM checkpoints.

A scorer maps a scene's candidates to (M,) scores, higher = better; EM scores are success
probabilities. ``ddg.em`` is imported softly: until it exports ``load_checkpoint`` a found
checkpoint is listed but loading it gives a clear error instead of a crash.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ddg.errors import DdgError
from ddg_viz._defaults import CHECKPOINT_SUFFIXES

GM_LIKELIHOOD = "GM likelihood"


@dataclass(frozen=True)
class Scorer:
    """A named ranking function ``score(bundle, candidates) -> (M,) float``."""

    name: str
    score: Callable
    is_em: bool = True
    differentiable: bool = False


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


def find_checkpoints(where: Path | None) -> list[Path]:
    """EM checkpoint files at ``where`` (a file, or a directory searched one level deep)."""
    if where is None:
        return []
    where = Path(where)
    if where.is_file():
        return [where]
    if not where.is_dir():
        return []
    return sorted(p for p in where.iterdir() if p.suffix in CHECKPOINT_SUFFIXES and p.is_file())


def load_checkpoint_scorer(path: Path, hand: str) -> Scorer:
    """A scorer for an EM checkpoint (safetensors + JSON sidecar); HandError for another hand.

    Each candidate is scored on the view it is paired with, in that view's camera frame, from
    the view's stored DDG depth PNG (``ddg.sensing.em_image_from_ddg``), as the EM was trained.
    """
    from ddg.em import EMRanker, load_checkpoint, to_camera_frame
    from ddg.sensing import em_image_from_ddg

    model, config, _ = load_checkpoint(Path(path), hand=hand)
    ranker = EMRanker(model, config)

    def score(bundle, cands):
        out = np.zeros(len(cands), np.float64)
        for v in np.unique(cands.view_id):  # one cached image pass per view
            sel = np.flatnonzero(cands.view_id == v)
            view = bundle.view(int(v))
            image = em_image_from_ddg(bundle.depth_image(int(v)), view.intrinsics)
            w_cam = to_camera_frame(cands.waypoints[sel], view.T_world_cam)
            out[sel] = ranker.score(image, w_cam, cands.grasp_type[sel])
        return out

    return Scorer(Path(path).stem, score, differentiable=True)
