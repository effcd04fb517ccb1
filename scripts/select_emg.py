"""Choose EM-G's training recipe on validation data: variants trained on the same features.

The paper's evaluation picks the top candidate among those GM1 proposed from one view, so the
figure that decides is the top-grasp success on validation cases: every candidate of a val
scene scored from one of its kept views (views 0, 1 and 2 of each scene; view 0 proposed them).
Each variant trains on the same precomputed features of the training store (``emg_samples``,
multi-view pairing) and stops early on the same validation store; test objects are never read.

    .venv/bin/python scripts/select_emg.py --train out/em_data/train --val out/em_data/val \
        --out out/em_data/select_emg.json

Prints one line per variant (top-grasp successes of the val cases in EM-G order and in GM1
order, ROC AUC over the cases' grasps, best epochs, seconds) and writes them as JSON. With
``--save CKPT`` the variant with the most top-grasp successes (ties: the higher AUC) is written
as a checkpoint, its sidecar naming the data, the recipe and this comparison.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np
import torch

from ddg.data import Dataset
from ddg.em import EMG, EMGConfig, emg_samples, grasp_vector, save_checkpoint, train_emg
from ddg.em._emg import EMGInput, emg_view
from ddg.em._store_source import in_view_frame, index_hash
from ddg.eval._em_quality import roc_auc
from ddg.hands import load_hand

VARIANTS = {
    "single": {},
    "ensemble 5": {"members": 5},
    "ranking 0.3": {"rank_weight": 0.3},
    "ensemble 5 + ranking 0.3": {"members": 5, "rank_weight": 0.3},
}


def val_cases(model: EMG, root: Path, views: int = 3) -> list[dict]:
    """Features of every candidate of each val scene as seen from each of its first views."""
    cases = []
    with Dataset.open(root) as ds:
        cols = ["grasp_id", "scene_id", "grasp_type", "outcome", "likelihood"]
        t = {k: np.asarray(v) for k, v in ds.grasps(columns=cols, order_by="grasp_id")
             .to_pydict().items()}  # fmt: skip
        for sid in np.unique(t["scene_id"]):
            sel = t["scene_id"] == sid
            a = ds.scene_arrays(str(sid))
            row = {int(g): i for i, g in enumerate(a["grasp_ids"])}
            idx = np.asarray([row[int(g)] for g in t["grasp_id"][sel]])
            for k in range(min(views, len(a["views"]))):
                v = a["views"][k]
                ev = emg_view(EMGInput(a["clouds"][k], v.T_world_cam, v.intrinsics), model.config)
                g = grasp_vector(in_view_frame(a["traj_world"][idx], v), t["grasp_type"][sel])
                with torch.no_grad():
                    f = model.features(ev, torch.as_tensor(g))
                cases.append({"view": k, "features": f, "success": t["outcome"][sel] == "success",
                              "likelihood": t["likelihood"][sel]})  # fmt: skip
    return cases


def score_cases(model: EMG, cases: list[dict]) -> dict:
    with torch.no_grad():
        sc = [torch.softmax(model.head(c["features"]), -1)[:, 1].numpy() for c in cases]
    em = [bool(c["success"][np.argmax(s)]) for c, s in zip(cases, sc, strict=True)]
    gm = [bool(c["success"][np.argmax(c["likelihood"])]) for c in cases]
    return {
        "cases": len(cases),
        "top_em": int(sum(em)),
        "top_gm": int(sum(gm)),
        "top_em_view0": int(sum(e for e, c in zip(em, cases, strict=True) if c["view"] == 0)),
        "cases_view0": sum(c["view"] == 0 for c in cases),
        "roc_auc": roc_auc(np.concatenate(sc), np.concatenate([c["success"] for c in cases])),
    }


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--train", type=Path, required=True)
    p.add_argument("--val", type=Path, required=True)
    p.add_argument("--max-views", type=int, default=6)
    p.add_argument("--variants", nargs="+", default=list(VARIANTS), choices=list(VARIANTS))
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--out", type=Path)
    p.add_argument("--save", type=Path, help="write the chosen variant's checkpoint here")
    args = p.parse_args()
    hand = load_hand("dlr2")
    base = EMG(EMGConfig.for_hand(hand))
    t0 = time.perf_counter()
    train = emg_samples(base, args.train, "split = 'train'", "all", args.max_views, args.seed)
    val = emg_samples(base, args.val, "split = 'val'", "paired")
    cases = val_cases(base, args.val)
    models = {}
    out = {"train_pairs": len(train), "train_scenes": len(np.unique(train.scene_id)),
           "features_s": round(time.perf_counter() - t0, 1), "variants": {}}  # fmt: skip
    print(f"{out['train_scenes']} train scenes, {len(train)} pairs, {len(cases)} val cases")
    for name in args.variants:
        kw = dict(VARIANTS[name])
        torch.manual_seed(args.seed)
        model = EMG(EMGConfig.for_hand(hand, members=kw.pop("members", 1)))
        t0 = time.perf_counter()
        r = train_emg(model, train, val, seed=args.seed, progress=False, **kw)
        row = {**score_cases(model, cases), "best_epochs": r.best_epochs,
               "seconds": round(time.perf_counter() - t0, 1)}  # fmt: skip
        out["variants"][name] = row
        models[name] = (model, r, kw)
        print(f"{name}: {json.dumps(row)}", flush=True)
        if args.out:
            args.out.write_text(json.dumps(out, indent=2))
    if args.save:
        best = max(out["variants"], key=lambda n: (out["variants"][n]["top_em"],
                                                  out["variants"][n]["roc_auc"]))  # fmt: skip
        model, r, kw = models[best]
        meta = {"index_hash": index_hash(args.train, "split = 'train'"),
                "train": {"data": str(args.train), "where": "split = 'train'", "rows": len(train),
                          "views": "all", "max_views": args.max_views, "seed": args.seed,
                          "members": model.config.members, **kw},
                "val": {"data": str(args.val), "where": "split = 'val'", "rows": len(val)},
                "chosen_by": {"script": "scripts/select_emg.py", "variant": best, **out},
                "metrics": r.metrics()}  # fmt: skip
        path = save_checkpoint(args.save, model, model.config, meta)
        print(f"chose {best!r}; wrote {path}")


if __name__ == "__main__":
    main()
