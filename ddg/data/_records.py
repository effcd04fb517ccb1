"""What the writer takes for one grasp, and the conversion of a scene's inputs to index rows."""

from __future__ import annotations

import hashlib
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np

from ddg.errors import ConfigError, DatasetError, known
from ddg.gm._demonstration import GRASP_TYPES
from ddg.sensing import EM_SIZE, View, ddg_depth_png
from ddg.sim import CAUSES, OUTCOMES, TrialResult

__all__ = ["GraspRecord", "default_scene_index", "depth_to_ddg", "scene_fields", "view_columns"]

_NAN4 = (math.nan, math.nan, math.nan, math.nan)


@dataclass(frozen=True)
class GraspRecord:
    """The index facts of one executed grasp (its trajectory and recording go alongside).

    Attributes:
        grasp_type: index into ``GRASP_TYPES`` (one-hot order).
        view_id: the view paired with the grasp (one of the scene's kept views).
        likelihood: the generative model's score of the grasp.
        gm_rank: rank among the scene's proposals, 0 = the top grasp.
        outcome: ``success`` | ``failure`` | ``collided``.
        cause: failure cause (``ddg.sim.CAUSES``) or None.
        lift_drift: (m, rad, m, rad) drift at the end of lift / hold; NaN where not reached.
        pushed: whether the object was pushed before closure; None when unknown.
    """

    grasp_type: int
    view_id: int
    likelihood: float
    gm_rank: int
    outcome: str
    cause: str | None = None
    lift_drift: tuple[float, float, float, float] = _NAN4
    pushed: bool | None = None

    def __post_init__(self) -> None:
        if not 0 <= int(self.grasp_type) < len(GRASP_TYPES):
            raise ConfigError(
                f"grasp_type must be 0..{len(GRASP_TYPES) - 1}; got {self.grasp_type}"
            )
        if self.outcome not in OUTCOMES:
            raise ConfigError(f"unknown outcome {self.outcome!r}; known: {known(OUTCOMES)}")
        if self.cause is not None and self.cause not in CAUSES:
            raise ConfigError(f"unknown cause {self.cause!r}; known: {known(CAUSES)}")
        if len(self.lift_drift) != 4:
            raise ConfigError(f"lift_drift must have 4 numbers; got {self.lift_drift}")
        if int(self.gm_rank) < 0:
            raise ConfigError(f"gm_rank must be >= 0; got {self.gm_rank}")

    @classmethod
    def from_trial(
        cls,
        result: TrialResult,
        *,
        view_id: int,
        likelihood: float,
        gm_rank: int,
        grasp_type: int | None = None,
    ) -> GraspRecord:
        """The record of a simulated trial (grasp type from the result unless given)."""
        gt = result.grasp_type if grasp_type is None else grasp_type
        if gt is None:
            raise ConfigError("grasp_type is needed: the TrialResult carries none")
        return cls(
            grasp_type=int(gt),
            view_id=int(view_id),
            likelihood=float(likelihood),
            gm_rank=int(gm_rank),
            outcome=result.outcome,
            cause=result.cause,
            lift_drift=tuple(float(v) for v in result.lift_drift),
            pushed=bool(result.pushed),
        )


def default_scene_index(scene_id: str) -> int:
    """A 40-bit index from the sha256 of ``scene_id`` (stable, needs no coordination)."""
    return int.from_bytes(hashlib.sha256(scene_id.encode()).digest()[:5], "little")


def scene_fields(scene) -> dict:
    """Scene (or its dict; imported scenes may lack physical values) → scene index fields."""
    d = scene.to_dict() if hasattr(scene, "to_dict") else dict(scene)
    for key in ("scene_id", "object_id"):
        if not d.get(key):
            raise ConfigError(f"scene record needs a {key!r}; got keys {sorted(d)}")

    def num(key):
        v = d.get(key)
        return None if v is None else float(v)

    return {
        "scene_id": str(d["scene_id"]),
        "object_id": str(d["object_id"]),
        "class": d.get("cls", d.get("class")),
        "split": d.get("split"),
        "position": None if d.get("position") is None else [float(v) for v in d["position"]],
        "quat_wxyz": None if d.get("quat_wxyz") is None else [float(v) for v in d["quat_wxyz"]],
        "scale": num("scale"),
        "mass": num("mass"),
        "friction": num("friction"),
        "seed": None if d.get("seed") is None else int(d["seed"]),
    }


def view_columns(views: Sequence[View]) -> dict:
    """Scene-row columns describing the kept views, in the given order."""
    ids = [int(v.view_id) for v in views]
    if len(set(ids)) != len(ids):
        raise ConfigError(f"view ids must be unique within a scene; got {ids}")
    return {
        "view_ids": ids,
        "view_T_world_cam": [np.asarray(v.T_world_cam).reshape(16).tolist() for v in views],
        "view_intrinsics": [[float(getattr(v.intrinsics, k)) for k in _INTR] for v in views],
    }


_INTR = ("width", "height", "fx", "fy", "cx", "cy", "near", "far")


def depth_to_ddg(depth: np.ndarray, view: View) -> np.ndarray:
    """A view's depth → (224, 224) uint16 DDG encoding (already-encoded input passes through)."""
    d = np.asarray(depth)
    if d.dtype == np.uint16 and d.shape == (EM_SIZE, EM_SIZE):
        return d
    if d.ndim != 2 or d.shape != view.intrinsics.shape or not np.issubdtype(d.dtype, np.floating):
        raise DatasetError(
            f"depth of view {view.view_id} must be ({EM_SIZE}, {EM_SIZE}) uint16 DDG-encoded "
            f"or {view.intrinsics.shape} float z-depth in metres; got {d.shape} {d.dtype}"
        )
    return ddg_depth_png(d, view.intrinsics)


def grasp_columns(records: Sequence[GraspRecord] | Mapping[str, Sequence]) -> dict:
    """Per-grasp columns (lists) from records or from a mapping of columns."""
    if isinstance(records, Mapping):
        cols = {k: list(v) for k, v in records.items()}
        n = len(next(iter(cols.values()), []))
        if "lift_drift" in cols:
            drift = np.asarray(cols.pop("lift_drift"), dtype=np.float64).reshape(n, 4)
        else:
            drift = np.full((n, 4), np.nan)
        recs = [
            GraspRecord(
                **{k: cols[k][i] for k in cols},
                lift_drift=tuple(drift[i]),
            )
            for i in range(n)
        ]
    else:
        recs = list(records)
    drift = np.asarray([r.lift_drift for r in recs], dtype=np.float64).reshape(len(recs), 4)
    out = {
        "grasp_type": [int(r.grasp_type) for r in recs],
        "grasp_type_name": [GRASP_TYPES[int(r.grasp_type)] for r in recs],
        "view_id": [int(r.view_id) for r in recs],
        "likelihood": [float(r.likelihood) for r in recs],
        "gm_rank": [int(r.gm_rank) for r in recs],
        "outcome": [r.outcome for r in recs],
        "cause": [r.cause for r in recs],
        "pushed": [r.pushed for r in recs],
    }
    for j, name in enumerate(("drift_t_lift", "drift_r_lift", "drift_t_hold", "drift_r_hold")):
        out[name] = [None if np.isnan(v) else float(v) for v in drift[:, j]]
    return out
