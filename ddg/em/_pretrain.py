"""Pre-trained image trunks for the EMs without ImageNet: a pretext task on our own depth views.

Paper context: every EM starts from ImageNet weights ("All EMs are initialised with ImageNet
weights"): EM1 and EM3 from VGG-16, EM2 from ResNet-50, and EM1 keeps VGG's 13 conv layers
frozen. ImageNet weights cannot be downloaded on the machines ddg is built on, so the trunks
would start random. This module replaces ImageNet by a supervised pretext task on the very
images the EMs see: the 3-channel depth/curvature EM image, made from the DDG depth PNG as
the store, the evaluation and the viewer make it, of single noisy views of the train objects
(:mod:`ddg.em._pretrain_data`). The images are upright (the camera's orientation, not the
PNG's flipped one); ``train_em`` turns the stored images upright (``EMConfig.upright``) when it
loads trunk weights. Three targets, each for a reason:

- **object class** (20 classes, cross-entropy): the global, semantic part of what ImageNet
  gives, on our objects; it trains the whole trunk and, for VGG, fc6 and fc7, which EM1 loads;
- **camera-frame surface normal** per stride-16 cell (cosine loss, weighted by the cell's object
  fraction): local 3-D shape, which a grasp depends on and which the class ignores (two mugs of
  one class are grasped differently by their handle's side);
- **object fraction** per cell (BCE with the soft fraction): where the object is against the
  table, the figure/ground split that the grasp's contact points need.

Networks (their trunks are exactly the EMs', built by the same functions at the same widths):

- "vgg16": ``features = vgg_features(width)`` as EM1/EM3, then torchvision's classifier layout:
  AdaptiveAvgPool2d((S/32, S/32)) → ``classifier`` = Linear fc6 (index 0), ReLU, Dropout,
  Linear fc7 (index 3), ReLU, Dropout, Linear → 20 (index 6), fc6/fc7 of EM1's shapes. The dense
  head (two 1×1 convs) reads the stride-16 map after conv5_3 and its ReLU, before pool 5.
- "resnet50": ``ResNetTrunk(width)`` as EM2 (stem + layer1..layer3, stride 16); global average
  pooling → Linear(20); the same dense head on the stride-16 output.

Input: the stored 224 px EM images resized to the preset's side exactly as
``EvaluativeModel.prepare_image`` does (bilinear, antialias), normalised per channel by the
mean/std of the pretext training images at 224 px (as ``fit_input_norm``). Augmentation: a
random shift of up to S/14 px per image, applied to image and targets alike, zero-filled
(0 is the EM image's "no depth"). No flips: they would change the camera frame's handedness.
No rotations either: the EMs see the camera's fixed orientation, and the grasp vector is in its
frame.

Training: Adam (lr 1e-3, weight decay 1e-4, batch 64), cosine decay over the planned epochs,
seeded per epoch (``[seed, epoch]``) so a resumed run equals an uninterrupted one; a
checkpoint per epoch in the work directory. The last epoch's trunk is written.

Output: ``<name>.safetensors`` with only the tensors the EMs' ``_backbone_targets`` read,
under torchvision's names (``features.*``, ``classifier.0.*``, ``classifier.3.*``; or
``conv1.*``, ``bn1.*``, ``layer1.*``..``layer3.*`` with batch-norm statistics), so
``--backbone-weights`` loads it as it would a local ImageNet file, and a JSON sidecar.
"""

from __future__ import annotations

import hashlib
import json
import math
import os
import time
from pathlib import Path

import numpy as np
import torch
import torch.nn.functional as F
from torch import nn

from ddg.em._backbones import ResNetTrunk, init_weights, vgg_features
from ddg.em._config import PRESETS, EMConfig
from ddg.em._pretrain_data import PretextArrays, load_pretext_arrays
from ddg.errors import ConfigError, DdgError, known

__all__ = [
    "TRUNK_ARCHS",
    "TRUNKS_DIR",
    "check_pretrain_args",
    "evaluate",
    "PretextNet",
    "pretext_loss",
    "pretrain_trunk",
    "shipped_trunk",
    "trunk_config",
    "write_trunk",
]

#: Trunk architectures and the EMs that load them.
TRUNK_ARCHS = {"vgg16": ("em1", "em3"), "resnet50": ("em2",)}
#: Where the shipped trunks live: ``<arch>_<preset>.safetensors`` + ``.json``.
TRUNKS_DIR = Path(__file__).parent / "checkpoints" / "trunks"
TRUNK_FORMAT = "ddg-trunk/1"
CELL = 16
"""Stride in pixels of the dense targets' cells."""


def trunk_config(arch: str, preset: str) -> EMConfig:
    """The EMConfig whose widths and image side the ``arch`` trunk is built at."""
    if arch not in TRUNK_ARCHS:
        raise ConfigError(f"unknown trunk arch {arch!r}; known: {known(TRUNK_ARCHS)}")
    if preset not in PRESETS:
        raise ConfigError(f"unknown preset {preset!r}; known: {known(PRESETS)}")
    return EMConfig(arch=TRUNK_ARCHS[arch][0], preset=preset)


def shipped_trunk(arch: str, preset: str) -> Path:
    """The shipped pre-trained trunk file for ``arch`` at ``preset`` (for --backbone-weights)."""
    trunk_config(arch, preset)
    path = TRUNKS_DIR / f"{arch}_{preset}.safetensors"
    if not path.is_file():
        have = sorted(p.stem for p in TRUNKS_DIR.glob("*.safetensors"))
        raise DdgError(
            f"no pre-trained {arch} trunk for preset {preset!r} is shipped ({path} is missing); "
            f"shipped: {', '.join(have) or 'none'}; make one with `ddg pretrain-trunk`"
        )
    return path


class _DenseHead(nn.Sequential):
    """Two 1×1 convs: (B, C, g, g) → (B, 4, g, g) = normal (3, unnormalised), fraction logit."""

    def __init__(self, c_in: int, hidden: int) -> None:
        super().__init__(nn.Conv2d(c_in, hidden, 1), nn.ReLU(inplace=True), nn.Conv2d(hidden, 4, 1))
        init_weights(self)


class PretextNet(nn.Module):
    """A trunk with a class head and a dense head: (B, 3, S, S) normalised images →
    (class logits (B, n_classes), dense (B, 4, S/16, S/16))."""

    def __init__(self, arch: str, preset: str, n_classes: int = 20, dropout: float = 0.5):
        super().__init__()
        cfg = trunk_config(arch, preset)
        self.arch, self.preset, self.image_size = arch, preset, cfg.image_size
        w = cfg.width
        if arch == "vgg16":
            self.features = vgg_features(w)
            side = cfg.image_size // 32
            self.avgpool = nn.AdaptiveAvgPool2d((side, side))
            self.classifier = nn.Sequential(
                nn.Linear(w(512) * side * side, w(4096)), nn.ReLU(True), nn.Dropout(dropout),
                nn.Linear(w(4096), w(4096)), nn.ReLU(True), nn.Dropout(dropout),
                nn.Linear(w(4096), n_classes),
            )  # fmt: skip
            init_weights(self.classifier)
            c16 = w(512)
        else:
            self.trunk = ResNetTrunk(w)
            c16 = self.trunk.out_channels
            self.fc = nn.Linear(c16, n_classes)
            init_weights(self.fc)
        self.dense = _DenseHead(c16, w(256))

    def forward(self, x: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        s = self.image_size
        if x.ndim != 4 or tuple(x.shape[1:]) != (3, s, s):
            raise ConfigError(
                f"pretext input has shape {tuple(x.shape)}; expected (B, 3, {s}, {s})"
            )
        if self.arch == "vgg16":
            f16 = self.features[:30](x)  # conv5_3 + ReLU, before the 5th max-pool
            z = torch.flatten(self.avgpool(self.features[30:](f16)), 1)
            return self.classifier(z), self.dense(f16)
        f16 = self.trunk(x)
        return self.fc(torch.flatten(F.adaptive_avg_pool2d(f16, 1), 1)), self.dense(f16)

    def trunk_state(self) -> dict[str, torch.Tensor]:
        """The tensors an EM loads, under torchvision's names (contiguous CPU copies)."""
        if self.arch == "vgg16":
            parts = {"features.": self.features, "classifier.0.": self.classifier[0],
                     "classifier.3.": self.classifier[3]}  # fmt: skip
        else:
            t = self.trunk
            parts = {"conv1.": t.conv1, "bn1.": t.bn1, "layer1.": t.layer1, "layer2.": t.layer2,
                     "layer3.": t.layer3}  # fmt: skip
        return {
            p + k: v.detach().cpu().contiguous().clone()
            for p, m in parts.items()
            for k, v in m.state_dict().items()
        }


def _shifted(x: torch.Tensor, shifts: np.ndarray) -> torch.Tensor:
    """Each image of (B, C, S, S) moved by its (dy, dx) pixels, zero-filled."""
    if not np.any(shifts):
        return x
    m = int(np.abs(shifts).max())
    p = F.pad(x, (m, m, m, m))
    s = x.shape[-1]
    return torch.stack([p[i, :, m - dy : m - dy + s, m - dx : m - dx + s]
                        for i, (dy, dx) in enumerate(shifts)])  # fmt: skip


def _batch(a: PretextArrays, idx, mean, std, shifts=None):
    """Normalised images and the cell targets (fraction (B, 1, g, g), unit normal (B, 3, g, g))."""
    x, fr, ns = (t[idx].float() for t in (a.images, a.fraction, a.normal_sum))
    if shifts is not None:
        x, fr, ns = (_shifted(t, shifts) for t in (x, fr, ns))
    x = (x - mean) / std
    fr_c, ns_c = F.avg_pool2d(fr, CELL), F.avg_pool2d(ns, CELL)
    return x, a.labels[idx], fr_c, F.normalize(ns_c, dim=1, eps=1e-8)


def pretext_loss(logits, dense, labels, fraction, normal) -> tuple[torch.Tensor, dict]:
    """Cross-entropy on the class + (1 − cos) on the normal weighted by each cell's object
    fraction + BCE of the fraction logit against the soft fraction; and the three parts."""
    ce = F.cross_entropy(logits, labels)
    cos = F.cosine_similarity(dense[:, :3], normal, dim=1, eps=1e-8)
    w = fraction[:, 0]
    nl = ((1.0 - cos) * w).sum() / w.sum().clamp_min(1e-6)
    bce = F.binary_cross_entropy_with_logits(dense[:, 3], w)
    loss = ce + nl + bce
    return loss, {"class": ce.item(), "normal": nl.item(), "fraction": bce.item()}


@torch.no_grad()
def evaluate(net: PretextNet, a: PretextArrays, mean, std, batch_size: int = 128) -> dict:
    """Pretext validation: class accuracy, mean normal angle error (degrees) on cells with an
    object fraction >= 0.5, cell mask IoU at 0.5, the loss, and the constant-answer baselines
    (majority class share; angle error of the mean normal)."""
    net.eval()
    correct, loss_sum, n = 0, 0.0, len(a)
    angles, inter, union, all_normals = [], 0, 0, []
    for i in range(0, n, batch_size):
        idx = torch.arange(i, min(i + batch_size, n))
        x, y, fr, nt = _batch(a, idx, mean, std)
        logits, dense = net(x)
        loss_sum += pretext_loss(logits, dense, y, fr, nt)[0].item() * len(idx)
        correct += int((logits.argmax(1) == y).sum())
        obj = fr[:, 0] >= 0.5
        cos = F.cosine_similarity(dense[:, :3], nt, dim=1).clamp(-1, 1)
        angles.append(torch.rad2deg(torch.acos(cos[obj])))
        all_normals.append(nt.permute(0, 2, 3, 1)[obj])
        pred = torch.sigmoid(dense[:, 3]) >= 0.5
        inter += int((pred & obj).sum())
        union += int((pred | obj).sum())
    ang, nrm = torch.cat(angles), torch.cat(all_normals)
    mean_n = F.normalize(nrm.mean(0), dim=0)
    base = torch.rad2deg(torch.acos((nrm @ mean_n).clamp(-1, 1)))
    counts = np.bincount(a.labels.numpy())
    return {
        "loss": loss_sum / n,
        "class_accuracy": correct / n,
        "normal_error_deg": float(ang.mean()) if len(ang) else math.nan,
        "mask_iou": inter / max(union, 1),
        "images": n,
        "object_cells": len(ang),
        "baseline_class_accuracy": float(counts.max() / n),
        "baseline_normal_error_deg": float(base.mean()) if len(base) else math.nan,
    }


def _settings(arch, preset, batch_size, lr, weight_decay, seed, manifest) -> dict:
    chunks = json.dumps(sorted(manifest["chunks"]), separators=(",", ":")).encode()
    return {"arch": arch, "preset": preset, "batch_size": batch_size, "lr": lr,
            "weight_decay": weight_decay, "seed": seed,
            "data_chunks_sha256": hashlib.sha256(chunks).hexdigest()}  # fmt: skip


def _resume(path: Path, settings: dict, net: nn.Module, opt) -> tuple[int, list]:
    """(next epoch, history) from the work directory's checkpoint, or (0, []) if none."""
    if not path.is_file():
        return 0, []
    ck = torch.load(path, map_location="cpu", weights_only=True)
    diff = {
        k: (ck["settings"].get(k), v) for k, v in settings.items() if ck["settings"].get(k) != v
    }
    if diff:
        raise ConfigError(
            f"pre-training checkpoint {path} was made with other settings (then, now): {diff}; "
            "pass another --work-dir or delete it to start afresh"
        )
    net.load_state_dict(ck["model"])
    opt.load_state_dict(ck["opt"])
    return int(ck["epoch"]) + 1, json.loads(ck["history"])


def check_pretrain_args(out, arch, preset, epochs, batch_size, lr, weight_decay, threads) -> None:
    """ConfigError naming the first bad argument of :func:`pretrain_trunk`."""
    trunk_config(arch, preset)
    if Path(out).suffix != ".safetensors":
        raise ConfigError(f"trunk file {out} must end in .safetensors")
    for name, v in (("epochs", epochs), ("batch_size", batch_size), ("threads", threads)):
        if v < 1:
            raise ConfigError(f"{name} {v} must be >= 1")
    if not lr > 0 or not weight_decay >= 0:
        raise ConfigError(f"lr {lr} must be > 0 and weight_decay {weight_decay} >= 0")


def pretrain_trunk(
    data: str | os.PathLike,
    out: str | os.PathLike,
    arch: str = "vgg16",
    preset: str = "lite",
    epochs: int = 10,
    work_dir: str | os.PathLike | None = None,
    batch_size: int = 64,
    lr: float = 1e-3,
    weight_decay: float = 1e-4,
    seed: int = 0,
    threads: int = 2,
    max_steps: int | None = None,
    progress: bool = True,
) -> dict:
    """Train the pretext network on a rendered set and write the trunk file; returns its sidecar.

    Args:
        data: a set rendered by ``render_pretrain_set`` with train and val scenes (all of its
            scenes are used).
        out: the trunk file to write (``.safetensors``; a ``.json`` sidecar goes beside it).
        epochs: epochs in all; a rerun with the same ``work_dir`` continues after the last one
            done (more epochs stretch the cosine schedule from where it is).
        work_dir: where the per-epoch checkpoint lives (default: ``<data>/runs/<arch>_<preset>``,
            beside the rendered set and, like it, out of version control).
        threads: torch CPU threads for the run.
        max_steps: stop each epoch after this many steps (smoke tests).
    """
    from tqdm import tqdm

    from ddg.em._pretrain_data import load_manifest

    check_pretrain_args(out, arch, preset, epochs, batch_size, lr, weight_decay, threads)
    cfg = trunk_config(arch, preset)
    out = Path(out)
    manifest = load_manifest(data)
    work = Path(work_dir) if work_dir else Path(data) / "runs" / f"{arch}_{preset}"
    work.mkdir(parents=True, exist_ok=True)
    old_threads = torch.get_num_threads()
    torch.set_num_threads(threads)
    try:
        s = cfg.image_size
        train = load_pretext_arrays(data, "train", s)
        val = load_pretext_arrays(data, "val", s)
        mean_np, std_np = train.stats
        mean = torch.tensor(mean_np, dtype=torch.float32).view(1, 3, 1, 1)
        std = torch.tensor(std_np, dtype=torch.float32).view(1, 3, 1, 1)
        with torch.random.fork_rng(devices=[]):
            torch.manual_seed(seed)
            net = PretextNet(arch, preset, n_classes=len(manifest["classes"]))
        opt = torch.optim.Adam(net.parameters(), lr=lr, weight_decay=weight_decay)
        settings = _settings(arch, preset, batch_size, lr, weight_decay, seed, manifest)
        ckpt = work / "checkpoint.pt"
        start, history = _resume(ckpt, settings, net, opt)
        n, bs = len(train), min(batch_size, len(train))
        steps = n // bs if max_steps is None else min(n // bs, max_steps)
        max_shift = s // 14
        for epoch in range(start, epochs):
            t0 = time.perf_counter()
            rng = np.random.default_rng([seed, epoch])
            torch.manual_seed(int(rng.integers(2**62)))  # dropout draws
            for g in opt.param_groups:
                g["lr"] = lr * 0.5 * (1.0 + math.cos(math.pi * epoch / epochs))
            perm = torch.from_numpy(rng.permutation(n))
            net.train()
            sums = {"loss": 0.0, "class": 0.0, "normal": 0.0, "fraction": 0.0}
            bar = tqdm(range(steps), desc=f"{arch} {preset} epoch {epoch + 1}/{epochs}",
                       unit="step", disable=not progress, leave=False)  # fmt: skip
            for step in bar:
                idx = perm[step * bs : (step + 1) * bs]
                shifts = rng.integers(-max_shift, max_shift + 1, size=(len(idx), 2))
                x, y, fr, nt = _batch(train, idx, mean, std, shifts)
                loss, parts = pretext_loss(*net(x), y, fr, nt)
                opt.zero_grad(set_to_none=True)
                loss.backward()
                opt.step()
                sums["loss"] += loss.item()
                for k, v in parts.items():
                    sums[k] += v
                bar.set_postfix(loss=f"{sums['loss'] / (step + 1):.3f}")
            bar.close()
            record = {"epoch": epoch + 1, "lr": opt.param_groups[0]["lr"], "steps": steps,
                      "train": {k: v / max(steps, 1) for k, v in sums.items()},
                      "val": evaluate(net, val, mean, std)}  # fmt: skip
            record["seconds"] = time.perf_counter() - t0
            history.append(record)
            if progress:
                v = record["val"]
                print(f"epoch {epoch + 1}/{epochs}: train loss {record['train']['loss']:.3f}, "
                      f"val class acc {v['class_accuracy']:.3f}, normal error "
                      f"{v['normal_error_deg']:.1f} deg, mask IoU {v['mask_iou']:.3f} "
                      f"({record['seconds']:.0f} s)", flush=True)  # fmt: skip
            tmp = ckpt.with_suffix(".tmp")
            torch.save({"model": net.state_dict(), "opt": opt.state_dict(), "epoch": epoch,
                        "history": json.dumps(history), "settings": settings}, tmp)  # fmt: skip
            os.replace(tmp, ckpt)
        if not history:
            raise ConfigError(f"pre-training checkpoint {ckpt} holds no finished epoch")
        meta = {
            "input_norm": {"image_mean": mean_np.tolist(), "image_std": std_np.tolist()},
            "trained_on": {
                "data": str(data),
                "objects": manifest["objects"],
                "images": {"train": len(train), "val": len(val)},
                "test_objects": 0,
                "render_seconds_per_image": manifest["seconds_per_image"],
                "scene_seeds": "1_000_000 + 1000 k + library index (ddg.em._pretrain_data)",
                "classes": manifest["classes"],
            },
            "training": {
                **settings,
                "optimiser": "Adam, cosine lr per epoch",
                "epochs": epochs,
                "max_shift_px": max_shift,
                "threads": threads,
                "max_steps": max_steps,
                "wall_seconds": sum(h["seconds"] for h in history),
            },  # fmt: skip
            "val": history[-1]["val"],
            "history": history,
        }
        return write_trunk(out, net, meta)
    finally:
        torch.set_num_threads(old_threads)


def write_trunk(path: str | os.PathLike, net: PretextNet, meta: dict | None = None) -> dict:
    """Write ``net``'s trunk tensors (torchvision names) to ``path`` (.safetensors) and its JSON
    sidecar (same stem); returns the sidecar."""
    from safetensors.torch import save_file

    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    state = net.trunk_state()
    tmp = path.with_name(path.name + ".tmp")
    # One metadata key: safetensors writes a metadata map in hash order, so several keys would
    # make the bytes (and the sha256) differ from one write of the same tensors to the next.
    tag = json.dumps(
        {"format": TRUNK_FORMAT, "arch": net.arch, "preset": net.preset}, sort_keys=True
    )
    save_file(state, str(tmp), metadata={"ddg": tag})
    os.replace(tmp, path)
    path.chmod(0o644)  # safetensors creates the file private to its owner
    h = hashlib.sha256(path.read_bytes()).hexdigest()
    cfg = trunk_config(net.arch, net.preset)
    side = {
        "format": TRUNK_FORMAT,
        "arch": net.arch,
        "preset": net.preset,
        "image_size": cfg.image_size,
        "width_div": cfg.width_div,
        "loads_into": list(TRUNK_ARCHS[net.arch]),
        "usage": f"ddg train-em --arch {TRUNK_ARCHS[net.arch][0]} --preset {net.preset} "
        f"--backbone-weights {path.name}",
        "weights_sha256": h,
        "bytes": path.stat().st_size,
        "tensors": {k: list(v.shape) for k, v in state.items()},
        "torch": torch.__version__,
        **(meta or {}),
    }
    spath = path.with_suffix(".json")
    tmp = spath.with_name(spath.name + ".tmp")
    tmp.write_text(json.dumps(side, indent=1))
    os.replace(tmp, spath)
    return side
