"""09 — A new hand from a spec file: load it, check its waypoints, run a trial with it.

A hand is a spec.toml next to an MJCF (format: ``ddg/hands/_spec.py``). With no ``--spec``,
this writes a modified copy of the built-in dlr2 spec to a temporary folder (another name,
actuators twice as strong, a narrower little-finger abduction range; the same MJCF), loads it
with ``ddg.hands.load_hand``, builds a side power grasp of a can for it, checks the waypoints
(``Hand.validate_waypoints``, batched FK, the table precheck) and runs the paper's trial.

Run: ``.venv/bin/python examples/09_new_hand.py [--spec PATH/spec.toml] [--object-id can_000]``
"""

from __future__ import annotations

import tempfile
from pathlib import Path

import numpy as np
import tyro

from ddg.errors import HandError
from ddg.hands import JOINT_TOLERANCE, builtin_hands, fk, load_hand
from ddg.objects import make_object
from ddg.scene import sample_scene
from ddg.sim import model_for_scene, power_grasp_for_cylinder, precheck_sweep, simulate


def write_modified_dlr2(folder: Path) -> Path:
    """A copy of the built-in dlr2 spec with a new name, stronger actuators and a new limit."""
    src = builtin_hands()["dlr2"]
    text = (
        src.read_text()
        .replace('name = "dlr2"', 'name = "dlr2_firm"')
        .replace('mjcf = "dlr2.xml"', f'mjcf = "{src.parent / "dlr2.xml"}"')
        .replace("forcerange = [-1.25, 1.25]", "forcerange = [-2.5, 2.5]")
    )
    text += "\n[limits]\nlittle_ABD = [-0.1, 0.1]\n"
    path = folder / "spec.toml"
    path.write_text(text)
    return path


def main(spec: Path | None = None, object_id: str = "can_000", seed: int = 3) -> None:
    """Load the hand of ``spec``, check a power grasp of ``object_id`` for it, simulate it.

    Args:
        spec: A hand spec.toml (default: a modified copy of the built-in dlr2 spec).
        object_id: Library object to grasp: an upright cylinder-like one (can, bottle, mug).
        seed: Scene seed (pose, scale, mass, friction).
    """
    with tempfile.TemporaryDirectory() as tmp:
        path = spec or write_modified_dlr2(Path(tmp))
        hand = load_hand(path)
        s = hand.spec  # the parsed spec.toml (ddg.hands.read_spec)
        print(f"spec {path}: {hand}, waypoint_dim {hand.waypoint_dim}, MJCF {s.mjcf.name}")
        print(f"  fingers {', '.join(f'{f} ({len(v)} links)' for f, v in s.fingers.items())}")
        print(f"  {len(s.actuators.joints)} actuators: kp {s.actuators.kp}, "
              f"force range {s.actuators.forcerange} N m; {len(s.coupling)} couplings")  # fmt: skip
        for j in s.limits:
            k = hand.joint_index(j)
            print(f"  [limits] {j}: hand range [{hand.lower[k]}, {hand.upper[k]}] rad")

        obj = make_object(object_id)
        scene = sample_scene(obj, seed)
        ext = obj.mesh.extents * scene.scale
        base = np.array([scene.position[0], scene.position[1], 0.0])
        w = power_grasp_for_cylinder(hand, base, ext[0] / 2, ext[2])
        w = hand.validate_waypoints(w)
        print(f"waypoints {w.shape}: finite, unit quaternions, joints within limits")
        T_world_link = fk(hand, w[-1])  # (L, 4, 4)
        z = T_world_link[:, 2, 3]
        print(f"FK at the grasp: {len(hand.links)} links, heights {z.min():.3f}..{z.max():.3f} m "
              f"above the table; wrist {np.round(w[-1, :3], 3)} m")  # fmt: skip
        k = hand.joint_index(next(iter(s.limits))) if s.limits else 0
        bad = w.copy()
        bad[-1, 7 + k] = hand.upper[k] + 2 * JOINT_TOLERANCE  # past the limit and its tolerance
        try:
            hand.validate_waypoints(bad)
        except HandError as exc:
            print(f"rejected as expected: {exc}")

        sm = model_for_scene(scene, hand=str(path))
        sweep = precheck_sweep(sm, w)
        touch = "clear" if sweep.hit_frame is None else f"touches at frame {sweep.hit_frame}"
        print(f"table precheck ({len(sweep.recording.time)} poses along the path): {touch}")
        r = simulate(sm, w)
    print(
        f"trial on {scene.scene_id} (friction {scene.friction:.2f}, mass {scene.mass:.3f} kg): "
        f"{r.outcome} ({r.cause or 'held'}), {r.n_steps} steps, {r.sim_time:.2f} s simulated, "
        f"{r.wall_time:.1f} s wall"
    )


if __name__ == "__main__":
    tyro.cli(main)
