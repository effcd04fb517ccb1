"""Training samples from a ddg store: one EM image per stored view, one grasp vector per grasp.

Each grasp is paired with one of its scene's views (data collection step 6); its sample is that
view's EM image and its trajectory in that view's camera frame (step 7), exactly as stored. The
image is computed from the stored DDG depth PNG (``ddg.sensing.em_image_from_ddg``), the form
the original data set also keeps, so a store imported from the original layout trains the same
way. Images are made once per view and shared by every grasp paired with it.

``views="all"`` pairs each grasp with every kept view of its scene instead: a grasp's outcome
does not depend on the camera, so each (grasp, view) pair is a sample, with the grasp's world
trajectory expressed in that view's camera frame as the store writes ``traj_cam``, up to 20×
the pairs of the stored pairing. The stored pairing stays the default: it is the paper's data set.

Everything is read up front (about 0.6 MB per view image); for stores that do not fit in memory,
:class:`ddg.em.StoreStream` gives the same samples read while training.
"""

from __future__ import annotations

import hashlib
import os

import numpy as np

from ddg.em._inputs import grasp_vector
from ddg.em._sources import ArraySource
from ddg.errors import ConfigError, DatasetError

__all__ = [
    "VIEW_PAIRINGS",
    "in_view_frame",
    "index_hash",
    "paired_rows",
    "store_source",
    "store_view_input",
]


def paired_rows(arrays: dict, grasp_ids, view_ids) -> tuple[np.ndarray, np.ndarray]:
    """For grasps of one scene (``arrays``: its ``Dataset.scene_arrays``): each grasp's row in
    the scene's ``traj_cam`` and the row (in ``views``/``depth``) of the view it is paired with."""
    row_of = {int(g): k for k, g in enumerate(arrays["grasp_ids"])}
    view_row = {int(v.view_id): k for k, v in enumerate(arrays["views"])}
    return (
        np.asarray([row_of[int(g)] for g in grasp_ids], np.int64),
        np.asarray([view_row[int(v)] for v in view_ids], np.int64),
    )


VIEW_PAIRINGS: tuple[str, ...] = ("paired", "all")
"""How :func:`store_source` pairs grasps with views: the stored view, or every kept view."""


def in_view_frame(traj_world: np.ndarray, view) -> np.ndarray:
    """World trajectories (N, 10, 7 + D) in ``view``'s camera frame, float32, exactly as the
    store writes ``traj_cam`` for the view a grasp is paired with."""
    from ddg.data._frames import to_frame
    from ddg.geometry import invert

    T_cam_world = np.broadcast_to(invert(view.T_world_cam), (len(traj_world), 4, 4))
    return to_frame(traj_world, T_cam_world).astype(np.float32)


def store_view_input(ranker, arrays: dict, k: int):
    """What ``ranker`` reads from view row ``k`` of a scene's ``Dataset.scene_arrays``: the EM
    image from the stored DDG depth PNG (EM1-EM3, as training reads it) or an ``EMGInput`` of
    the stored cloud (EM-G)."""
    v = arrays["views"][k]
    if getattr(ranker, "view_input", "image") == "cloud":
        from ddg.em._emg import EMGInput

        if arrays["clouds"] is None:
            raise DatasetError(f"scene {arrays['row']['scene_id']} has no stored clouds for EM-G")
        return EMGInput(arrays["clouds"][k], v.T_world_cam, v.intrinsics)
    from ddg.sensing import em_image_from_ddg

    return em_image_from_ddg(arrays["depth"][k], v.intrinsics)


def store_source(
    root: str | os.PathLike, where: str | None = None, views: str = "paired"
) -> ArraySource:
    """An :class:`ArraySource` of the grasps of the store at ``root`` matching ``where`` (SQL).

    Labels: success → 1; failure and collided (with the table) → 0. Tags keep the outcome and
    the generative model (lower-case, e.g. ``gm1``) for the paper's balancing policy. ``views``
    is ``"paired"`` (one sample per grasp, its stored view) or ``"all"`` (one sample per grasp
    and kept view of its scene; see the module docstring).
    """
    from ddg.data import Dataset
    from ddg.sensing import em_image_from_ddg

    if views not in VIEW_PAIRINGS:
        raise ConfigError(f"unknown view pairing {views!r}; known: {', '.join(VIEW_PAIRINGS)}")
    with Dataset.open(root) as ds:
        cols = ["grasp_id", "scene_id", "view_id", "grasp_type", "outcome", "gm"]
        rows = ds.grasps(where=where, columns=cols, order_by="grasp_id").to_pydict()
        if not rows["grasp_id"]:
            raise DatasetError(f"{root}: no grasps match {where!r}; nothing to train on")
        images, image_index, traj, types = [], [], [], []
        order = np.argsort(np.asarray(rows["scene_id"]), kind="stable")
        by_scene: dict[str, list[int]] = {}
        for i in order:
            by_scene.setdefault(rows["scene_id"][i], []).append(int(i))
        picked = []
        for scene_id, idx in by_scene.items():  # one array read per scene
            a = ds.scene_arrays(scene_id)
            g_rows, v_rows = paired_rows(
                a, [rows["grasp_id"][i] for i in idx], [rows["view_id"][i] for i in idx]
            )
            first = len(images)
            for k, v in enumerate(a["views"]):
                images.append(em_image_from_ddg(a["depth"][k], v.intrinsics))
            if views == "paired":
                image_index.extend((first + v_rows).tolist())
                traj.extend(a["traj_cam"][g_rows])
                types.extend(int(rows["grasp_type"][i]) for i in idx)
                picked.extend(idx)
                continue
            world = a["traj_world"][g_rows]
            for k, v in enumerate(a["views"]):
                image_index.extend([first + k] * len(idx))
                traj.extend(in_view_frame(world, v))
                types.extend(int(rows["grasp_type"][i]) for i in idx)
                picked.extend(idx)
    grasps = grasp_vector(np.stack(traj), np.asarray(types))
    outcome = np.asarray(rows["outcome"], dtype=object)[picked].astype(str)
    gm = np.char.lower(np.asarray(rows["gm"], dtype=object)[picked].astype(str))
    return ArraySource(np.stack(images), np.asarray(image_index), grasps, outcome, gm)


def index_hash(root: str | os.PathLike, where: str | None = None) -> str:
    """sha256 of the (grasp id, outcome) pairs a source would train on, for checkpoint sidecars."""
    from ddg.data import Dataset

    with Dataset.open(root) as ds:
        t = ds.grasps(where=where, columns=["grasp_id", "outcome"], order_by="grasp_id")
    h = hashlib.sha256()
    h.update(np.asarray(t.column("grasp_id").to_pylist(), dtype="<i8").tobytes())
    h.update("\n".join(t.column("outcome").to_pylist()).encode())
    return h.hexdigest()
