"""A change of the shipped demonstrations, judged on validation cases only (issue #15).

GM1's and GM2's top-ranked grasps on the same 100 val cases as ``trial_details.py`` and
``gm2_budget.py`` (val objects; the case's view and GM1's seed as ``ddg eval-gea --split val``
draws them, GM2's as ``gm2_budget.py``'s), with the demonstrations as they are now, stored
under ``--label``. The demonstrations before a change are the label ``before``:
``--import-before`` reads them from
those two studies' results, which must have been run first with their default ``--out``
(their GM1 ``today`` and GM2 ``s1+t4+q1500`` are today's settings of the old demonstrations;
the runs are deterministic, so a re-run gives the same grasps).

Rule, fixed before any result was seen: a change goes to the test cases only if GM1's top
grasp does not lose against ``before`` on val (more successes, McNemar on the same cases
reported) and GM2's does not lose by more than 2.

Tried (2026-12-25), label ``fork-pinch``: the pinch type's demonstration (a teacup's wall
pinched by thumb and forefinger, nearly the pinch support's grasp without its middle finger)
re-made on a training fork: the same thumb-forefinger pinch of its flat handle's top, 20 mm
below the end (``_plate_pinch`` on the handle's cross-section). As a scripted grasp it held
52 of 58 training forks, spoons and spatulas in two randomised scenes each, where the power
tube's wrap held 6 of 24 (all 18 forks dropped or missed). On val: GM1 51 → 51 (0 lost,
0 won; no top grasp changed its type or outcome: the pinch's two contact experts give its
grasps a log-likelihood of about 55 on a val fork against the six-link wrap's 118, and its
three best transfers there made no contact, the hand coming from the side, not from above;
a flat face's curvature frame leaves the turn about its normal free, the likely reason);
GM2 69 → 60 (15 lost, 6 won, p = 0.078).
Not taken; the demonstration and recipe stay as they were.

    .venv/bin/python scripts/demo_val.py --label fork-pinch [--cases 100] [--workers 2]
    .venv/bin/python scripts/demo_val.py --import-before   # once, from the earlier studies

Resumable: each finished case is one line of ``OUT/cases.jsonl``; a re-run skips those.
"""

from __future__ import annotations

import os

for _v in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_v, "1")

import argparse  # noqa: E402
import json  # noqa: E402
from collections import Counter  # noqa: E402
from pathlib import Path  # noqa: E402

from ddg.gm._demonstration import GRASP_TYPES  # noqa: E402

SEED = 0
GMS = {"gm1": (1, 10), "gm2": (3, 50)}
"""GM → (the last word of its seed, grasps per type): GM1 as ``ddg eval-gea`` proposes, GM2 as
``gm2_budget.py`` does (its results are the baseline; ``eval-gea`` seeds GM2 with one more
word since its variants share one proposal)."""


def run_case(scene_id: str, label: str) -> dict:
    """One val case: capture, both GMs propose on the case's view, their top grasps simulated."""
    import numpy as np

    from ddg.capture import capture_scene
    from ddg.errors import SensingError
    from ddg.eval._gea import case_view
    from ddg.gm._pretrained import default_gm
    from ddg.objects import make_object
    from ddg.scene import parse_scene_id, scene_from_id
    from ddg.sim import simulate

    scene = scene_from_id(scene_id)
    cap = capture_scene(scene, make_object(parse_scene_id(scene_id)[0]))
    if not cap.views:
        return {"scene": scene_id, "label": label, "skipped": "no kept view"}
    v = case_view(cap.views, SEED, scene.seed)
    out = {"scene": scene_id, "label": label, "view": v.view_id}
    for gm, (word, per_type) in GMS.items():
        try:
            props = default_gm(gm).propose(
                v.cloud.points, v.view.position, [SEED, scene.seed, word], per_type
            )
        except SensingError as e:
            out[gm] = {"outcome": "no_grasp", "cause": "no_proposal", "why": str(e)}
            continue
        top = props.top(1)
        g = int(top.grasp_type[0])
        r = simulate(scene, np.asarray(top.waypoints[0]), grasp_type=g)
        out[gm] = {"outcome": r.outcome, "cause": r.cause, "grasp_type": g}
    return out


def import_before(sink: Path) -> None:
    """The label ``before`` from the two earlier val studies' stored cases."""
    for f, script in (
        ("out/trial_details", "trial_details.py"),
        ("out/gm2_budget", "gm2_budget.py"),
    ):
        if not Path(f, "cases.jsonl").is_file():
            raise SystemExit(f"{f}/cases.jsonl not found: run scripts/{script} first (its "
                             "default --out), then --import-before")  # fmt: skip
    from _val_cases import load_cases

    gm1 = load_cases(Path("out/trial_details/cases.jsonl"))
    gm2 = load_cases(Path("out/gm2_budget/cases.jsonl"))
    sink.parent.mkdir(parents=True, exist_ok=True)
    with open(sink, "a") as f:
        for scene, a in gm1.items():
            if "skipped" in a or scene not in gm2 or "skipped" in gm2[scene]:
                continue
            t, b = a["variants"]["today"], gm2[scene]["settings"]["s1+t4+q1500"]
            row = {"scene": scene, "label": "before", "view": a["view"],
                   "gm1": {"outcome": t["outcome"], "cause": t["cause"],
                           "grasp_type": a["grasp_type"]},
                   "gm2": {"outcome": b["outcome"], "cause": b.get("cause")}}  # fmt: skip
            f.write(json.dumps(row) + "\n")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--label", help="name of the demonstrations as they are now")
    ap.add_argument("--import-before", action="store_true")
    ap.add_argument("--cases", type=int, default=100)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--out", type=Path, default=Path("out/demo_val"))
    a = ap.parse_args()
    from _val_cases import first_cases, paired, run_cases

    from ddg.data._generate import plan_scenes

    sink = a.out / "cases.jsonl"
    if a.import_before:
        import_before(sink)
    by_label: dict[str, dict[str, dict]] = {}
    if sink.is_file():
        for line in sink.read_text().splitlines():
            r = json.loads(line)
            by_label.setdefault(r["label"], {})[r["scene"]] = r
    scenes = plan_scenes("val", 2 * a.cases + 50)
    if a.label:
        from ddg.gm._pretrained import default_gm

        for gm in GMS:  # learned (and cached) once here, not by every worker
            default_gm(gm)
        done = by_label.setdefault(a.label, {})
        todo = [(s, (a.label,)) for s in scenes if s not in done]
        n_ok = lambda: sum("skipped" not in r for r in done.values())  # noqa: E731
        run_cases(sink, done, todo, run_case, a.workers, lambda s: n_ok() < a.cases)
    base = first_cases(by_label.get("before", {}), scenes, a.cases)
    for label, done in by_label.items():
        cases = first_cases(done, scenes, a.cases)
        print(f"\n{label}: {len(cases)} val cases (val objects), top-ranked grasp, seed {SEED}")
        for gm in GMS:
            ok = [c[gm]["outcome"] == "success" for c in cases]
            line = f"  {gm}: {sum(ok)}/{len(cases)}"
            if label != "before" and [c["scene"] for c in base] == [c["scene"] for c in cases]:
                line += "  vs before: " + paired([c[gm]["outcome"] == "success" for c in base], ok)
            causes = Counter(c[gm]["cause"] for c in cases if c[gm]["cause"])
            print(line + "  " + ", ".join(f"{k} {v}" for k, v in causes.most_common()))
            top = Counter(GRASP_TYPES[c[gm]["grasp_type"]] for c in cases if "grasp_type" in c[gm])
            if top:
                print("    top types: " + ", ".join(f"{k} {v}" for k, v in top.most_common()))


if __name__ == "__main__":
    main()
