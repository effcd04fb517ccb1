"""04 — Run one grasp trial in MuJoCo.

Builds a can scene, places a scripted side power grasp of the built-in 20-joint hand around it,
and runs the paper's trial: table-collision precheck, approach, close, lift 1 m, hold 2 s. The
same grasp is then tried with a slippery can (friction 0.05), which falls out during the lift.

Run: ``.venv/bin/python examples/04_simulate_grasp.py``
"""

from __future__ import annotations

import dataclasses

import numpy as np
import tyro

from ddg.hands import load_hand
from ddg.objects import make_object
from ddg.scene import sample_scene
from ddg.sim import power_grasp_for_cylinder, simulate


def main(object_id: str = "can_000", seed: int = 3) -> None:
    """Run the scripted power grasp on a can, then on the same can made slippery.

    Args:
        object_id: a library can (the scripted grasp wraps a cylinder).
        seed: the scene's randomisation seed.
    """
    obj = make_object(object_id)
    scene = sample_scene(obj, seed)
    ext = obj.mesh.extents * scene.scale
    base = np.array([scene.position[0], scene.position[1], 0.0])
    waypoints = power_grasp_for_cylinder(load_hand("dlr2"), base, ext[0] / 2, ext[2])
    for s in (scene, dataclasses.replace(scene, friction=0.05)):
        r = simulate(s, waypoints)
        print(
            f"friction {s.friction:.2f}: {r.outcome} ({r.cause or 'held'}), "
            f"{r.n_steps} steps, {len(r.recording.time)} recorded frames"
        )


if __name__ == "__main__":
    tyro.cli(main)
