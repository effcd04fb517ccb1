"""Synthetic scenes and grasps with realistic column distributions (tests, benchmarks, demos).

No simulation: outcomes, causes, drifts and trajectories are drawn at random with roughly the
paper's proportions (≈ 45 % successes, a few % collided, 10 grasp types, 20 classes, 3 splits).
"""

from __future__ import annotations

import math

import numpy as np

from ddg.data._records import GraspRecord
from ddg.data._writer import N_WAYPOINTS
from ddg.gm._demonstration import GRASP_TYPES
from ddg.objects import library_specs
from ddg.scene import Scene
from ddg.sensing import CARMINE_1_09, EM_SIZE, View, look_at
from ddg.sim import CAUSES, TrialRecording

__all__ = ["synthetic_batch", "synthetic_recording", "synthetic_scene", "synthetic_scene_id"]

_OUTCOMES = np.array(["success", "failure", "collided"])
_P_OUTCOME = np.array([0.45, 0.51, 0.04])
_FAIL_CAUSES = np.array([c for c in CAUSES if c != "collided_table"])


def synthetic_recording(rng: np.random.Generator, n_frames: int = 40, n_joints: int = 20):
    """A small, well-formed TrialRecording (frames at 33 Hz, 0–3 contacts per frame)."""
    per = rng.integers(0, 4, n_frames)
    c = int(per.sum())
    q = rng.normal(size=(n_frames, 4))
    q /= np.linalg.norm(q, axis=1, keepdims=True)
    pose = np.concatenate([rng.normal(size=(n_frames, 3)), q], axis=1).astype(np.float32)
    return TrialRecording(
        time=(np.arange(n_frames) / 33.0).astype(np.float32),
        phase=np.minimum(np.arange(n_frames) * 4 // n_frames, 3).astype(np.int8),
        wrist=pose,
        joints=rng.uniform(0, 1, (n_frames, n_joints)).astype(np.float32),
        object_pose=pose[::-1].copy(),
        contact_offsets=np.concatenate([[0], np.cumsum(per)]).astype(np.int32),
        contact_pos=rng.normal(size=(c, 3)).astype(np.float32),
        contact_normal=rng.normal(size=(c, 3)).astype(np.float32),
        contact_force=rng.uniform(0, 2, c).astype(np.float32),
        contact_link=rng.integers(0, 21, c).astype(np.int16),
    )


def _trajectories(rng: np.random.Generator, n: int, n_joints: int) -> np.ndarray:
    """(n, 10, 7 + D) float32 approach paths: wrist moving in towards the object, joints closing."""
    start = rng.normal(0.0, 0.15, (n, 1, 3)) + [0.0, 0.0, 0.35]
    end = rng.normal(0.0, 0.03, (n, 1, 3)) + [0.0, 0.0, 0.08]
    t = np.linspace(0.0, 1.0, N_WAYPOINTS)[None, :, None]
    q = rng.normal(size=(n, 1, 4))
    q /= np.linalg.norm(q, axis=-1, keepdims=True)
    q = np.where(q[..., :1] < 0, -q, q)
    j0 = rng.uniform(0.1, 0.3, (n, 1, n_joints))
    j1 = rng.uniform(0.3, 1.4, (n, 1, n_joints))
    out = np.concatenate(
        [start + t * (end - start), np.broadcast_to(q, (n, N_WAYPOINTS, 4)), j0 + t * (j1 - j0)],
        axis=2,
    )
    return out.astype(np.float32)


def _outcomes(rng: np.random.Generator, n: int) -> tuple[np.ndarray, np.ndarray]:
    outcome = _OUTCOMES[rng.choice(3, n, p=_P_OUTCOME)]
    cause = np.where(
        outcome == "collided", "collided_table", _FAIL_CAUSES[rng.integers(0, len(_FAIL_CAUSES), n)]
    ).astype(object)
    cause[outcome == "success"] = None
    return outcome, cause


def synthetic_scene_id(index: int) -> str:
    """The scene id of ``synthetic_scene(index)``, without building the scene."""
    return f"{library_specs()[index % 294].object_id}-{1000 + index}"


def synthetic_scene(
    index: int,
    n_grasps: int = 12,
    n_views: int = 3,
    seed: int = 0,
    recordings: bool = True,
    n_joints: int = 20,
) -> dict:
    """Keyword arguments for ``DatasetWriter.write_scene`` (plus ``scene_index``) of scene
    ``index``: a library object, ``n_views`` views, (224, 224) uint16 depth, random grasps."""
    rng = np.random.default_rng([seed, index])
    spec = library_specs()[index % 294]
    scene = Scene(
        scene_id=synthetic_scene_id(index),
        object_id=spec.object_id,
        cls=spec.cls,
        split=spec.split,
        position=(0.0, 0.0, 0.0),
        quat_wxyz=(math.cos(index / 2), 0.0, 0.0, math.sin(index / 2)),
        scale=float(rng.uniform(0.9, 1.1)),
        mass=float(rng.uniform(0.05, 0.5)),
        friction=float(rng.uniform(0.5, 1.0)),
        seed=1000 + index,
    )
    views = []
    for v in range(n_views):
        az, el, r = rng.uniform(0, 2 * np.pi), np.radians(rng.uniform(30, 57)), 0.8
        eye = r * np.array([np.cos(el) * np.cos(az), np.cos(el) * np.sin(az), np.sin(el)])
        views.append(View(look_at(eye, (0.0, 0.0, 0.05)), CARMINE_1_09, v))
    depth = [rng.integers(20000, 40000, (EM_SIZE, EM_SIZE)).astype(np.uint16) for _ in views]
    outcome, cause = _outcomes(rng, n_grasps)
    grasps = [
        GraspRecord(
            grasp_type=int(rng.integers(0, len(GRASP_TYPES))),
            view_id=int(rng.integers(n_views)),
            likelihood=float(-k - rng.uniform()),
            gm_rank=k,
            outcome=str(outcome[k]),
            cause=cause[k],
            lift_drift=(math.nan,) * 4
            if outcome[k] == "collided"
            else tuple(float(x) for x in rng.uniform(0, 0.05, 4)),
            pushed=bool(rng.uniform() < 0.1),
        )
        for k in range(n_grasps)
    ]
    recs = [
        synthetic_recording(rng, int(rng.integers(5, 30)), n_joints)
        if recordings and o != "collided"
        else None
        for o in outcome
    ]
    return {
        "scene": scene,
        "views": views,
        "depth": depth,
        "grasps": grasps,
        "trajectories": _trajectories(rng, n_grasps, n_joints),
        "recordings": recs,
        "scene_index": index,
    }


def synthetic_batch(
    first: int,
    n_scenes: int,
    mean_grasps: int = 120,
    seed: int = 0,
    n_joints: int = 20,
    gm: str = "GM1",
) -> tuple[dict, dict, dict]:
    """Vectorised (scenes, grasps, arrays) columns for ``DatasetWriter.write_batch``: scenes
    ``first .. first + n_scenes − 1``, about ``mean_grasps`` grasps each, no views."""
    rng = np.random.default_rng([seed, first])
    specs = library_specs()
    idx = np.arange(first, first + n_scenes)
    objs = [specs[i % len(specs)] for i in idx.tolist()]
    counts = rng.integers(mean_grasps // 2, mean_grasps * 3 // 2 + 1, n_scenes)
    n = int(counts.sum())
    sids = [f"{o.object_id}-{i}" for o, i in zip(objs, idx.tolist(), strict=True)]
    scenes = {
        "scene_id": sids,
        "scene_index": idx,
        "object_id": [o.object_id for o in objs],
        "class": [o.cls for o in objs],
        "split": [o.split for o in objs],
        "gm": [gm] * n_scenes,
        "scale": rng.uniform(0.9, 1.1, n_scenes),
        "mass": rng.uniform(0.03, 0.8, n_scenes),
        "friction": rng.uniform(0.5, 1.0, n_scenes),
        "seed": idx,
        "n_grasps": counts,
        "n_views": np.zeros(n_scenes, np.int32),
        "has_em": [False] * n_scenes,
        "has_cloud": [False] * n_scenes,
    }
    rep = np.repeat(np.arange(n_scenes), counts)
    starts = np.concatenate([[0], np.cumsum(counts)[:-1]])
    rank = np.arange(n) - np.repeat(starts, counts)
    outcome, cause = _outcomes(rng, n)
    types = rng.integers(0, len(GRASP_TYPES), n).astype(np.int8)
    drift = rng.uniform(0, 0.05, (n, 4)).astype(np.float32)
    grasps = {
        "scene_id": np.asarray(sids, object)[rep],
        "object_id": np.asarray(scenes["object_id"], object)[rep],
        "split": np.asarray(scenes["split"], object)[rep],
        "class": np.asarray(scenes["class"], object)[rep],
        "gm": np.full(n, gm, object),
        "grasp_type": types,
        "grasp_type_name": np.asarray(GRASP_TYPES, object)[types],
        "view_id": rng.integers(0, 20, n).astype(np.int32),
        "likelihood": (-rank - rng.uniform(0, 1, n)).astype(np.float32),
        "gm_rank": rank,
        "outcome": outcome.astype(object),
        "cause": cause,
        "pushed": rng.uniform(0, 1, n) < 0.1,
        "drift_t_lift": drift[:, 0],
        "drift_r_lift": drift[:, 1],
        "drift_t_hold": drift[:, 2],
        "drift_r_hold": drift[:, 3],
    }
    traj = _trajectories(rng, n, n_joints)
    arrays = {"traj_world": traj, "traj_cam": traj + np.float32(0.001)}
    return scenes, grasps, arrays
