"""Which image trunk the paper-architecture EMs should start from, measured on validation data.

The paper initialises EM1's VGG-16 (and EM2's ResNet-50) from ImageNet and freezes EM1's 13 conv
layers. ImageNet weights cannot be downloaded where this project trains, so ``ddg
pretrain-trunk`` pre-trains the trunks on rendered depth views of train objects instead. This
script trains one architecture several ways on the same training grasps and reports each on
the validation store (val objects only; test objects are never read):

- ``frozen random``: the paper's recipe with a random trunk (frozen convs are a fixed random
  projection; the previously shipped ``em1_lite`` was trained this way);
- ``scratch``: every layer trained from random initialisation;
- ``pre-trained, frozen``: the shipped pre-trained trunk, convs frozen (the paper's recipe with
  our stand-in for ImageNet); its conv output is computed once per view;
- ``pre-trained, fine-tuned``: the pre-trained trunk as initialisation, every layer trained.

Figures per variant: ROC AUC and balanced accuracy over the validation grasps (each with its
stored view), top-grasp successes per validation scene in EM order against GM order, epochs
and wall time. Variants that train the convs cost a forward and backward pass of the trunk per
pair, so ``--train-scenes`` bounds the data (the same data for every variant).

    .venv/bin/python scripts/compare_trunks.py --train out/em_data/train --val out/em_data/val \
        --arch em1 --train-scenes 100 --out out/em_data/trunks_em1.json
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import time
from pathlib import Path

import torch

from ddg.data import Dataset
from ddg.em import EMConfig, build_model, make_ranker, train_em
from ddg.em._pretrain import shipped_trunk
from ddg.em._store_source import store_source
from ddg.eval import em_evaluation
from ddg.hands import load_hand

TRUNK_OF = {"em1": "vgg16", "em2": "resnet50", "em3": "vgg16"}


def _where(root: Path, n: int) -> str:
    with Dataset.open(root) as ds:
        ids = sorted(ds.scenes(columns=["scene_id"]).column(0).to_pylist())[:n]
    return "scene_id IN (" + ", ".join(f"'{s}'" for s in ids) + ")"


def run(args) -> dict:
    torch.set_num_threads(args.threads)
    base = EMConfig.for_hand(load_hand("dlr2"), arch=args.arch, preset=args.preset)
    trunk = shipped_trunk(TRUNK_OF[args.arch], args.preset)
    where = _where(args.train, args.train_scenes)
    out: dict = {"arch": args.arch, "preset": args.preset, "trunk": str(trunk), "variants": {}}
    sources = {v: store_source(args.train, where, views=v) for v in set(args.views)}
    val = store_source(args.val, None)
    variants = {
        "frozen random": (13, None, True),
        "scratch": (0, None, False),
        "pre-trained, frozen": (13, trunk, True),
        "pre-trained, fine-tuned": (0, trunk, False),
    }
    for name in args.variants:
        frozen, weights, keep_model = variants[name]
        for views in args.views:
            if views == "all" and frozen == 0:
                continue  # every pair a trunk pass: hours on a CPU
            # EM2's 13 frozen layers are its stem and first 4 bottleneck blocks (EMConfig)
            config = dataclasses.replace(base, frozen_image_layers=frozen)
            model = build_model(config, weights, seed=args.seed) if keep_model else None
            t0 = time.perf_counter()
            r = train_em(config, sources[views], val, epochs=args.epochs, batch_size=64,
                         lr=args.lr, patience=args.patience, seed=args.seed, model=model,
                         backbone_weights=None if keep_model else weights,
                         progress=False)  # fmt: skip
            seconds = time.perf_counter() - t0
            rep = em_evaluation(args.val, make_ranker(r.model, r.config), None, progress=False)
            s = rep.summary
            row = {
                "views": views,
                "train_pairs": len(sources[views]),
                "best_epoch": r.best_epoch + 1,
                "epochs_run": len(r.history),
                "seconds": round(seconds, 1),
                "val_roc_auc": s["classification"]["roc_auc"],
                "val_balanced_accuracy": s["classification"]["balanced_accuracy"],
                "val_top_em": s["top_grasp"]["em_successes"],
                "val_top_gm": s["top_grasp"]["gm_successes"],
                "val_scenes": s["top_grasp"]["scenes"],
            }
            out["variants"][f"{name} ({views})"] = row
            print(f"{name} ({views}): {json.dumps(row)}", flush=True)
            if args.out:
                args.out.write_text(json.dumps(out, indent=2))
    return out


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--train", type=Path, required=True)
    p.add_argument("--val", type=Path, required=True)
    p.add_argument("--arch", choices=sorted(TRUNK_OF), default="em1")
    p.add_argument("--preset", choices=["lite", "paper"], default="lite")
    p.add_argument("--train-scenes", type=int, default=100)
    p.add_argument("--views", nargs="+", choices=["paired", "all"], default=["paired"])
    every = ["frozen random", "pre-trained, frozen", "scratch", "pre-trained, fine-tuned"]
    p.add_argument("--variants", nargs="+", default=every)
    p.add_argument("--epochs", type=int, default=20)
    p.add_argument("--patience", type=int, default=4)
    p.add_argument("--lr", type=float, default=0.001)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--threads", type=int, default=2)
    p.add_argument("--out", type=Path)
    run(p.parse_args())


if __name__ == "__main__":
    main()
