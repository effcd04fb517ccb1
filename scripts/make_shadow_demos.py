"""Demonstrations for the Shadow hand (the `shadow` extra), found by a seeded search and kept
only after a successful trial, then GM1 learned from them — the new-hand path of
docs/new_hand.md run end to end from the command line's library calls.

The shipped demonstrations are scripted for the built-in hand (``ddg/gm/demos/_recipes.py``
names its joints). For another hand this script searches side grasps instead
(:func:`side_grasp`): the palm faces the object's vertical axis from a random azimuth and
height with the fingers across it, the wrist is moved in until the palm is ``GAP`` from the
surface, the fingers are at the hand's open pre-shape (the trial closes them by the spec's
closing motion), and the grasp's approach (``ddg.gm.demos.demo_waypoints``) is simulated;
the first success per object is saved with ``record_demonstration`` (as ``ddg demo-record``).

    .venv/bin/python scripts/make_shadow_demos.py [--out out/shadow] [--tries 300]

Then: ``ddg learn-gm --demos out/shadow/demos --hand shadow --out out/shadow/gm1.npz`` and
``ddg propose --scene mug_021-0 --hand shadow --gm out/shadow/gm1.npz --out p.npz``.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np
from scipy.spatial.transform import Rotation

from ddg.gm.demos import ObjectDistance, demo_waypoints, link_distances, record_demonstration
from ddg.hands import load_hand
from ddg.hands._fk import fk
from ddg.objects import make_object
from ddg.scene import parse_scene_id, scene_from_id
from ddg.sim import model_for_scene, simulate

OBJECTS = {"power": "can_000-0", "power_tube": "bottle_000-0", "power_edge": "shaker_001-0"}
"""Grasp type → training scene searched for it."""
GAP = 0.01
"""Palm-to-surface gap the wrist is moved in to, m."""
REACH = 0.35
"""How far from the object's axis the approach starts, m."""
ANCHOR = "robot0:mfproximal"
"""The link put on the approach line through the object's axis."""


def side_grasp(h, mesh, dist, rng) -> np.ndarray:
    """A random side power grasp: the palm faces the object's vertical axis with the fingers
    across it (roll about the approach within 0.4 rad of ±90°), the middle finger's root on the
    approach line (so the closing fingers wrap the object rather than the air beyond the palm)
    at 50-95 % of the object's height, moved in until the palm is ``GAP`` from the surface."""
    lo, hi = mesh.bounds
    c = (lo + hi) / 2
    theta = rng.uniform(0, 2 * np.pi)
    z = lo[2] + rng.uniform(0.5, 0.95) * (hi[2] - lo[2])
    a = -np.array([np.cos(theta), np.sin(theta), 0.0])  # towards the axis
    roll = rng.choice([-1.0, 1.0]) * np.pi / 2 + rng.uniform(-0.4, 0.4)
    fingers = Rotation.from_rotvec(roll * a).apply([0.0, 0.0, 1.0])
    # the rotation taking the hand's palm normal to a and its finger direction to `fingers`
    rot, _ = Rotation.align_vectors([a, fingers], [h.palm_normal, h.finger_direction])
    x, y, zq, w = rot.as_quat()
    g = np.zeros(7 + h.n_joints)
    g[3:7] = [w, x, y, zq]
    g[7:] = h.open_config
    root = fk(h, g)[h.links.index(ANCHOR), :3, 3]  # the anchor with the wrist at the origin
    start = np.array([c[0], c[1], z]) - a * REACH - (root - np.dot(root, a) * a)
    palm = h.links.index(h.spec.palm)
    s, step = 0.0, 0.01
    while s < REACH:  # move in, 1 cm then 2.5 mm steps, until the palm is GAP from the surface
        g[:3] = start + a * s
        d = link_distances(h, g, dist)
        if d.min() < 0 or d[palm] <= GAP:
            if step < 0.005:
                break
            s, step = s - step, step / 4
        s += step
    g[:3] = start + a * max(s - step, 0.0)
    return g


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, default=Path("out/shadow"))
    ap.add_argument("--tries", type=int, default=300)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--scene", action="append", default=[], metavar="TYPE=SCENE_ID",
                    help="grasp type and library scene to search (repeatable; default: "
                    + ", ".join(f"{k}={v}" for k, v in OBJECTS.items()) + ")")  # fmt: skip
    args = ap.parse_args()
    objects = dict(a.split("=", 1) for a in args.scene) if args.scene else OBJECTS
    h = load_hand("shadow")
    folder = args.out / "demos"
    folder.mkdir(parents=True, exist_ok=True)
    for gtype, sid in objects.items():
        path = folder / f"{gtype}.npz"
        if path.is_file():
            print(f"{gtype}: {path} exists", flush=True)
            continue
        scene, obj = scene_from_id(sid), make_object(parse_scene_id(sid)[0])
        mesh = scene.place(obj.mesh)
        dist = ObjectDistance(mesh)
        target = model_for_scene(scene, hand="shadow")
        rng = np.random.default_rng([args.seed, len(gtype)])
        outcomes: dict[str, int] = {}
        for k in range(args.tries):
            g = side_grasp(h, mesh, dist, rng)
            w = demo_waypoints(h, g)
            r = simulate(target, w)
            key = r.cause or r.outcome
            outcomes[key] = outcomes.get(key, 0) + 1
            if r.success:
                demo, _ = record_demonstration(scene, obj, w, gtype, "shadow",
                                               name=f"{gtype}:{obj.object_id}:shadow")  # fmt: skip
                demo.save(path)
                print(
                    f"{gtype} on {sid}: success at try {k + 1}; wrote {path}; {outcomes}",
                    flush=True,
                )
                break
        else:
            print(f"{gtype} on {sid}: no success in {args.tries} tries: {outcomes}", flush=True)


if __name__ == "__main__":
    main()
