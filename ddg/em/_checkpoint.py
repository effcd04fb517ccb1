"""EM checkpoints: ``<name>.safetensors`` weights + ``<name>.json`` sidecar; no pickle.

The sidecar records the format version, arch, preset, full EMConfig (input normalisation
included), hand name and joint names, the caller's meta (training-index hash, metrics) and
the sha256 and tensor names of the weights file, all verified on load.
"""

from __future__ import annotations

import hashlib
import json
import os
from pathlib import Path

import torch
from safetensors.torch import load_file, save_file

from ddg.em._config import EMConfig
from ddg.em._models import _ARCH, EvaluativeModel
from ddg.errors import ConfigError, DdgError, HandError

__all__ = [
    "CHECKPOINT_FORMAT",
    "CHECKPOINT_VERSION",
    "load_checkpoint",
    "make_ranker",
    "save_checkpoint",
    "sidecar_path",
]

CHECKPOINT_FORMAT = "ddg-em-checkpoint"
CHECKPOINT_VERSION = 1


def sidecar_path(path: str | os.PathLike) -> Path:
    """The JSON sidecar next to a ``.safetensors`` weights file."""
    return Path(path).with_suffix(".json")


def _weights_path(path: str | os.PathLike) -> Path:
    p = Path(path)
    return p if p.suffix == ".safetensors" else p.with_suffix(".safetensors")


def _sha256(path: Path) -> str:
    h = hashlib.sha256()
    with path.open("rb") as f:
        for chunk in iter(lambda: f.read(1 << 20), b""):
            h.update(chunk)
    return h.hexdigest()


def save_checkpoint(
    path: str | os.PathLike,
    model: EvaluativeModel,
    config: EMConfig | None = None,
    meta: dict | None = None,
) -> Path:
    """Write ``path`` (.safetensors; the suffix is added if missing) and its JSON sidecar.

    ``meta`` is any JSON-ready dict of the caller, e.g. ``{"index_hash": ..., "metrics": ...}``.
    Returns the weights path.
    """
    config = config or model.config
    if config.arch != model.config.arch or config.preset != model.config.preset:
        raise ConfigError(
            f"config is for {config.arch}/{config.preset}, the model is "
            f"{model.config.arch}/{model.config.preset}"
        )
    meta = dict(meta or {})
    try:
        json.dumps(meta)
    except TypeError as exc:
        raise ConfigError(f"checkpoint meta is not JSON-serialisable: {exc}") from exc
    wpath = _weights_path(path)
    wpath.parent.mkdir(parents=True, exist_ok=True)
    state = {k: v.detach().cpu().contiguous() for k, v in model.state_dict().items()}
    save_file(state, str(wpath), metadata={"format": CHECKPOINT_FORMAT})
    sidecar = {
        "format": CHECKPOINT_FORMAT,
        "format_version": CHECKPOINT_VERSION,
        "arch": config.arch,
        "preset": config.preset,
        "hand": {
            "name": config.hand,
            "joint_names": list(config.joint_names),
            "waypoint_dim": config.waypoint_dim,
        },
        "config": config.to_dict(),
        "index_hash": meta.pop("index_hash", None),
        "metrics": meta.pop("metrics", None),
        "meta": meta,
        "weights_file": wpath.name,
        "weights_sha256": _sha256(wpath),
        "tensors": {k: list(v.shape) for k, v in state.items()},
    }
    tmp = sidecar_path(wpath).with_suffix(".json.tmp")
    tmp.write_text(json.dumps(sidecar, indent=1))
    tmp.replace(sidecar_path(wpath))
    return wpath


def _check_hand(side: dict, hand, where: Path) -> None:
    stored = side["hand"]
    name = hand if isinstance(hand, str) else hand.name
    if stored["name"] != name:
        raise HandError(f"checkpoint {where} was trained for hand {stored['name']!r}, not {name!r}")
    if not isinstance(hand, str):
        names = list(hand.joint_names)
        if stored["waypoint_dim"] != hand.waypoint_dim or (
            stored["joint_names"] and stored["joint_names"] != names
        ):
            raise HandError(
                f"checkpoint {where} has joints {stored['joint_names']} (waypoint_dim "
                f"{stored['waypoint_dim']}); hand {name!r} has {names} ({hand.waypoint_dim})"
            )


def load_checkpoint(
    path: str | os.PathLike, hand=None, arch: str | None = None, device: str | torch.device = "cpu"
) -> tuple[EvaluativeModel, EMConfig, dict]:
    """Load a checkpoint written by :func:`save_checkpoint`, verified; the model is in eval mode.

    Args:
        hand: expected hand (name or ``Hand``); another hand raises HandError.
        arch: expected arch; another raises ConfigError.

    Returns (model, config, sidecar dict). A weights file whose sha256 differs from the
    sidecar's, or whose tensors are missing, extra or reshaped, raises DdgError.
    """
    wpath = _weights_path(path)
    spath = sidecar_path(wpath)
    for p in (wpath, spath):
        if not p.is_file():
            raise DdgError(
                f"checkpoint file {p} does not exist (a checkpoint is .safetensors + .json)"
            )
    try:
        side = json.loads(spath.read_text())
    except (OSError, json.JSONDecodeError) as exc:
        raise DdgError(f"checkpoint sidecar {spath} is not valid JSON: {exc}") from exc
    if side.get("format") != CHECKPOINT_FORMAT or side.get("format_version") != CHECKPOINT_VERSION:
        raise DdgError(
            f"{spath} is format {side.get('format')!r} v{side.get('format_version')}; expected "
            f"{CHECKPOINT_FORMAT!r} v{CHECKPOINT_VERSION}"
        )
    if arch is not None and side["arch"] != arch:
        raise ConfigError(
            f"checkpoint {wpath} is an {side['arch']} model, not the requested {arch}"
        )
    if hand is not None:
        _check_hand(side, hand, wpath)
    digest = _sha256(wpath)
    if digest != side["weights_sha256"]:
        raise DdgError(
            f"checkpoint {wpath} was modified: its sha256 {digest[:12]}… differs from the "
            f"sidecar's {side['weights_sha256'][:12]}…; refusing to load it"
        )
    if side["arch"] == "emg":
        from ddg.em._emg import EMG, EMGConfig

        config = EMGConfig.from_dict(side["config"])
        model = EMG(config)
    else:
        config = EMConfig.from_dict(side["config"])
        model = _ARCH[config.arch](config)  # weights follow; no init log
    state = load_file(str(wpath))
    own = model.state_dict()
    missing, extra = sorted(set(own) - set(state)), sorted(set(state) - set(own))
    if missing or extra:
        raise DdgError(
            f"checkpoint {wpath} does not fit a {config.arch}/{config.preset} model: missing "
            f"tensors {missing[:5]}, extra tensors {extra[:5]} (first five of each)"
        )
    bad = [k for k in own if tuple(own[k].shape) != tuple(state[k].shape)]
    if bad:
        raise DdgError(
            f"checkpoint {wpath}: tensor {bad[0]} has shape {tuple(state[bad[0]].shape)}, "
            f"expected {tuple(own[bad[0]].shape)}"
        )
    model.load_state_dict(state, strict=True)
    return model.to(device).eval(), config, side


def make_ranker(model, config=None):
    """The ranker of a loaded model: ``EMGRanker`` for EM-G, ``EMRanker`` for EM1-EM3. Both
    score camera-frame grasps on one view; ``ranker.view_input`` says what a view is for it
    ("image": the EM image; "cloud": an ``EMGInput``)."""
    from ddg.em._emg import EMG, EMGRanker
    from ddg.em._ranker import EMRanker

    if isinstance(model, EMG):
        return EMGRanker(model, config)
    return EMRanker(model, config)
