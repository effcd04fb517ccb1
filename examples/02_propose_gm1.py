"""02 — Propose grasps with GM1, for a library scene and for a mesh of your own.

Takes GM1 learned from the ten shipped demonstrations (one grasp model per grasp type; learned
once and cached on disk by `ddg.gm.default_gm1`), then proposes
ranked grasps from a single view's cloud: first for one view of a library scene, then for a user
mesh standing upright at the world origin (by default a box written to ``OUT/box.stl``). It
prints the ten most likely grasps of each with their type and likelihood, and saves each set of
proposals as the .npz that ``ddg propose`` writes (``ddg simulate`` runs it).

Run: ``.venv/bin/python examples/02_propose_gm1.py [--mesh PATH.obj|.stl] [--out DIR]``
"""

from __future__ import annotations

from pathlib import Path

import trimesh
import tyro

from ddg.capture import capture_scene
from ddg.gm import GM1, GRASP_TYPES, GM1Params, Proposals, default_gm1
from ddg.objects import ObjectModel, load_user_mesh, make_object
from ddg.scene import Scene, parse_scene_id, scene_from_id


def user_scene(mesh_path: Path, mass: float = 0.15, friction: float = 1.0) -> Scene:
    """A user's mesh as ``ddg propose --mesh`` places it: upright, base at z = 0, at the origin."""
    stem = f"user_{mesh_path.stem}"
    return Scene(scene_id=f"{stem}-0", object_id=stem, cls="user", split="user",
                 position=(0.0, 0.0, 0.0), quat_wxyz=(1.0, 0.0, 0.0, 0.0), scale=1.0,
                 mass=mass, friction=friction, seed=0)  # fmt: skip


def propose_view(
    gm: GM1, scene: Scene, obj: ObjectModel, view: int, seed: int, per_type: int
) -> Proposals:
    """GM1's proposals from the cloud of one rendered view of ``scene``."""
    v = capture_scene(scene, obj).view(view)
    print(f"{scene.scene_id} view {v.view_id}: {len(v.cloud)} object points")
    return gm.propose(v.cloud.points, v.view.position, seed, per_type=per_type)


def show_and_save(props: Proposals, out: Path, name: str, target: str) -> None:
    print(f"{'rank':>4}  {'grasp type':<14} {'log-likelihood':>14}")
    for i in props.best(10):
        print(f"{props.rank[i]:>4}  {GRASP_TYPES[props.grasp_type[i]]:<14} "
              f"{props.likelihood[i]:>14.2f}")  # fmt: skip
    path = props.save(out / f"{name}.npz")
    print(f"{len(props)} proposals; wrote {path}  (try: ddg simulate --grasps {path} {target})\n")


def main(
    scene: str = "mug_021-0",
    mesh: Path | None = None,
    view: int = 0,
    out: Path = Path("out/examples/02"),
    per_type: int = 10,
    n_candidates: int = GM1Params.n_candidates,
    steps: int = GM1Params.n_steps,
    seed: int = 0,
) -> None:
    """Propose with GM1 for a library scene and a user mesh; print and save both.

    Args:
        scene: Library scene id OBJECT-SEED (default: the first scene of the bundled demo store).
        mesh: A mesh file of your own (.obj, .stl, .ply, .glb, metres, z up); default: a box.
        view: Which of the 20 views to propose from (0: the generating view I0).
        out: Directory the proposals (.npz) are written to.
        per_type: Grasps kept per grasp type (the paper's 10).
        n_candidates: Initial candidates per grasp model (GM1's 200; fewer is faster).
        steps: Hill-climbing steps of the search (GM1's 50; fewer is faster).
        seed: Seed of the search; the same seed gives the same grasps.
    """
    # Learned from the shipped demonstrations once (about 10 s), then read from the disk cache.
    gm = default_gm1("dlr2", GM1Params(n_candidates=n_candidates, n_steps=steps))  # cached
    out.mkdir(parents=True, exist_ok=True)

    library = scene_from_id(scene)
    props = propose_view(gm, library, make_object(parse_scene_id(scene)[0]), view, seed, per_type)
    show_and_save(props, out, f"{scene}_v{view}", f"--scene {scene}")

    if mesh is None:  # kept beside the proposals, so `ddg simulate --mesh` can run them
        mesh = out / "box.stl"
        trimesh.creation.box((0.06, 0.08, 0.14)).export(mesh)  # a carton, 6 x 8 x 14 cm
    user = user_scene(mesh)
    obj = ObjectModel(object_id=user.object_id, cls="user", split="user",
                      mesh=load_user_mesh(mesh))  # fmt: skip
    props = propose_view(gm, user, obj, view, seed, per_type)
    show_and_save(props, out, f"{user.object_id}_v{view}", f"--mesh {mesh}")


if __name__ == "__main__":
    tyro.cli(main)
