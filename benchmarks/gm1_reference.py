"""The GM1 reference set of the trial benchmarks: ≥ 500 GM1 grasps from test scenes, cached.

Scenes are spread over the test objects (every k-th of ``plan_scenes("test", n)``, so many
classes), and from each scene's GM1 proposal (view I0, the generation's seed) grasps are taken
at evenly spaced GM ranks, top-ranked and poorly ranked alike, as ``ddg generate`` tries them.
The set depends only on the GM, the object library and the capture code; it is cached under
``out/bench_sim/`` keyed by its size, and rebuilt (about 2 minutes) when the file is missing.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

__all__ = ["outcome_kind", "reference_set"]


def outcome_kind(cause: str) -> str:
    """The fidelity check's outcome classes: success, collided (the table precheck), failure."""
    return {"success": "success", "collided_table": "collided"}.get(cause, "failure")


def _build(n_scenes: int, per_scene: int) -> dict[str, np.ndarray]:
    from ddg.capture import capture_scene
    from ddg.data._generate import plan_scenes
    from ddg.gm._pretrained import default_gm1
    from ddg.objects import library_specs, make_object
    from ddg.scene import parse_scene_id, scene_from_id

    gm = default_gm1()
    n_test = sum(s.split == "test" for s in library_specs())
    plan = plan_scenes("test", n_test)
    picks = [plan[k] for k in np.linspace(0, n_test - 1, n_scenes).round().astype(int)]
    waypoints, types, scenes = [], [], []
    for i, sid in enumerate(picks):
        scene = scene_from_id(sid)
        cap = capture_scene(scene, make_object(parse_scene_id(sid)[0]), n_views=1)
        i0 = cap.views[0]
        rng = np.random.default_rng([0, scene.seed])
        props = gm.propose(i0.cloud.points, i0.view.position, rng, per_type=10)
        order = props.best(len(props))
        take = order[np.linspace(0, len(order) - 1, min(per_scene, len(order))).round().astype(int)]
        waypoints.append(props.waypoints[take])
        types.append(props.grasp_type[take])
        scenes += [sid] * len(take)
        print(f"  reference set: scene {i + 1}/{len(picks)} {sid}", flush=True)
    return {
        "waypoints": np.concatenate(waypoints),
        "grasp_type": np.concatenate(types).astype(np.int64),
        "scene": np.array(scenes),
    }


def reference_set(n_scenes: int = 25, per_scene: int = 20, root: str = "out/bench_sim") -> dict:
    """``{"waypoints": (N, 10, 27), "grasp_type": (N,), "scene": (N,) scene ids}``."""
    path = Path(root) / f"gm1_reference_{n_scenes}x{per_scene}.npz"
    if not path.exists():
        print(f"building the GM1 reference set ({n_scenes} test scenes x {per_scene}) ...")
        data = _build(n_scenes, per_scene)
        path.parent.mkdir(parents=True, exist_ok=True)
        tmp = path.with_suffix(".tmp.npz")
        np.savez(tmp, **data)
        tmp.replace(path)
    with np.load(path) as f:
        return {k: f[k] for k in f.files}
