"""``ddg pretrain-trunk``: pre-train an EM image trunk on rendered depth views (no ImageNet)."""

from __future__ import annotations

import dataclasses
from pathlib import Path
from typing import Literal

from ddg._commands._output import check_suffix, emit_json


@dataclasses.dataclass
class PretrainTrunk:
    """Render single views of train/val objects (if not yet done) and pre-train a VGG-16 or
    ResNet-50 trunk on object class, surface normals and object mask; the trunk file loads
    with ``ddg train-em --backbone-weights`` as a local ImageNet file would."""

    data: Path = Path("out/pretrain/data")
    """Pre-training set directory; rendered (or completed) first, so a rerun resumes."""
    out: Path | None = None
    """Trunk file to write (.safetensors + .json sidecar); default out/pretrain/ARCH_PRESET."""
    arch: Literal["vgg16", "resnet50"] = "vgg16"
    """vgg16: EM1/EM3's trunk (+ EM1's fc6/fc7); resnet50: EM2's stem + layer1..layer3."""
    preset: Literal["lite", "paper"] = "lite"
    """lite: 1/8 widths at 112 px (CPU-sized); paper: published widths at 224 px."""
    epochs: int = 10
    """Epochs in all (a rerun continues after the last finished one)."""
    scenes_per_object: int = 1
    """Scenes rendered per train/val object (20 views each); a larger value adds scenes."""
    n_views: int = 20
    """Views sampled per scene not yet rendered (views with < 250 object points are dropped)."""
    work_dir: Path | None = None
    """Per-epoch checkpoint directory (default: DATA/runs/ARCH_PRESET)."""
    batch_size: int = 64
    """Batch size."""
    lr: float = 1e-3
    """Adam's starting learning rate (cosine decay over --epochs)."""
    weight_decay: float = 1e-4
    """Adam's L2 penalty."""
    seed: int = 0
    """Seed of initialisation, shuffling, shifts and dropout."""
    threads: int = 2
    """torch CPU threads (use 1 while other jobs keep the cores busy: 2 then ran 7x slower)."""
    max_steps: int | None = None
    """Stop each epoch after this many steps (smoke runs)."""
    json: bool = False
    """Print the sidecar as JSON."""

    def run(self) -> int:
        from ddg.em._pretrain import check_pretrain_args, pretrain_trunk
        from ddg.em._pretrain_data import PretrainSetConfig, load_manifest, render_pretrain_set

        out = self.out or Path("out/pretrain") / f"{self.arch}_{self.preset}.safetensors"
        check_suffix(out, (".safetensors",), "safetensors trunk weights and a .json sidecar")
        check_pretrain_args(out, self.arch, self.preset, self.epochs, self.batch_size, self.lr,
                            self.weight_decay, self.threads)  # fmt: skip
        config = PretrainSetConfig(scenes_per_object=self.scenes_per_object, n_views=self.n_views)
        if (self.data / "manifest.json").is_file():  # a set made for some objects stays so
            kept = load_manifest(self.data).get("config", {}).get("object_ids", ())
            config = dataclasses.replace(config, object_ids=tuple(kept))
        render_pretrain_set(self.data, config, progress=not self.json)
        side = pretrain_trunk(
            self.data, out, self.arch, self.preset, self.epochs, self.work_dir, self.batch_size,
            self.lr, self.weight_decay, self.seed, self.threads, self.max_steps,
            progress=not self.json,
        )  # fmt: skip
        if self.json:
            emit_json({"trunk": str(out), **{k: v for k, v in side.items() if k != "history"}})
            return 0
        v, t = side["val"], side["training"]
        print(
            f"wrote {out} ({side['bytes'] / 1e6:.1f} MB): {len(side['history'])} epoch(s) in "
            f"{t['wall_seconds'] / 60:.1f} min; val class accuracy {v['class_accuracy']:.3f}, "
            f"normal error {v['normal_error_deg']:.1f} deg, mask IoU {v['mask_iou']:.3f}"
        )
        print(f"use it with: {side['usage'].replace(out.name, str(out))}")
        return 0
