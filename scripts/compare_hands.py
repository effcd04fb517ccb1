"""The top grasp of a hand's GM1 against the built-in hand's on the same test scenes.

On the first ``--scenes`` test scenes of ``plan_scenes("test", ...)`` (view I0, the
generation's seed), the shipped GM1 of the built-in hand and a GM1 learned for another hand
(``ddg learn-gm``, e.g. from ``scripts/make_shadow_demos.py``) each propose; each top grasp is
simulated with its own hand. Printed: successes with n for both and McNemar's exact p on the
paired outcomes. Test scenes are only reported here; nothing is chosen on them.

    .venv/bin/python scripts/compare_hands.py --gm out/shadow/gm1.npz --hand shadow
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from ddg.capture import capture_scene
from ddg.data._generate import plan_scenes
from ddg.eval import mcnemar_p
from ddg.gm._learn import load_gm
from ddg.gm._pretrained import default_gm1
from ddg.objects import make_object
from ddg.scene import parse_scene_id, scene_from_id
from ddg.sim import model_for_scene, simulate


def top_outcome(gm, view, scene, obj, hand: str) -> str:
    props = gm.propose(view.cloud.points, view.view.position, 0, per_type=10)
    if len(props) == 0:
        return "no_proposal"
    target = model_for_scene(scene, hand=hand)
    r = simulate(target, props.waypoints[int(props.best(1)[0])])
    return r.cause or r.outcome


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--gm", type=Path, required=True, help="the other hand's GM file")
    ap.add_argument("--hand", default="shadow")
    ap.add_argument("--scenes", type=int, default=20)
    args = ap.parse_args()
    other, builtin = load_gm(args.gm), default_gm1("dlr2")
    rows = []
    for sid in plan_scenes("test", args.scenes):
        scene, obj = scene_from_id(sid), make_object(parse_scene_id(sid)[0])
        view = capture_scene(scene, obj, n_views=1).views[0]
        a = top_outcome(builtin, view, scene, obj, "dlr2")
        b = top_outcome(other, view, scene, obj, args.hand)
        rows.append((sid, a, b))
        print(f"{sid:18s} dlr2 {a:16s} {args.hand} {b}", flush=True)
    ok_a = np.array([a == "success" for _, a, _ in rows])
    ok_b = np.array([b == "success" for _, _, b in rows])
    n = len(rows)
    p = mcnemar_p(int(np.sum(ok_a & ~ok_b)), int(np.sum(~ok_a & ok_b)))
    print(
        f"top grasp success on {n} test scenes: dlr2 (shipped GM1, 10 demonstrations) "
        f"{ok_a.sum()}/{n}, {args.hand} ({args.gm}) {ok_b.sum()}/{n}; McNemar exact p = {p:.3g}"
    )


if __name__ == "__main__":
    main()
