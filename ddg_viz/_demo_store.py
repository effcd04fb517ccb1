"""A small store with real views and clouds but synthetic grasps (until ``ddg generate`` runs).

Scenes are library scenes captured by ``ddg.capture`` (real depth, real segmented clouds);
grasps, outcomes and recordings come from ``ddg.data._synthetic`` (no simulation), with the
approach paths moved onto the object so the candidate hands sit where a grasp would.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ddg.capture import capture_scene, object_centre
from ddg.data import DatasetWriter
from ddg.data._synthetic import synthetic_scene
from ddg.objects import library_specs, make_object
from ddg.scene import scene_from_id


def build_demo_store(root: str | Path, n_scenes: int = 3, n_grasps: int = 12, n_views: int = 3):
    """Write ``n_scenes`` library scenes into a new store at ``root``; returns the scene ids."""
    specs = library_specs()
    ids = []
    with DatasetWriter(root, generation={"demo": "ddg_viz._demo_store"}) as w:
        for k in range(n_scenes):
            spec = specs[(k * 37) % len(specs)]
            scene = scene_from_id(f"{spec.object_id}-{k + 1}")
            obj = make_object(spec.object_id)
            cap = capture_scene(scene, obj, n_views=n_views + 2)
            views = cap.views[:n_views]
            syn = synthetic_scene(k, n_grasps=n_grasps, n_views=len(views))
            traj = syn["trajectories"].copy()
            traj[..., :3] += object_centre(scene, obj).astype(np.float32) - traj[:, -1:, :3]
            traj[..., :3] += np.linspace(0.15, 0.0, traj.shape[1])[None, :, None] * [0, 0, 1]
            grasps = syn["grasps"]
            for g in grasps:
                object.__setattr__(g, "view_id", views[g.view_id % len(views)].view_id)
            w.write_scene(
                scene,
                [v.view for v in views],
                [v.frame.depth for v in views],
                grasps,
                traj,
                syn["recordings"],
                clouds=[v.cloud.points for v in views],
            )
            ids.append(scene.scene_id)
    return ids
