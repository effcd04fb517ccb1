"""The GM1 that ships with ddg: one grasp model learned from each of the ten demonstrations.

Learning takes about a second per demonstration, so the learned models are cached on disk under
``$DDG_CACHE/gm/`` (default ``~/.cache/ddg/gm/``), keyed by a hash of the demonstration files,
the parameters and the hand's spec and MJCF files: a changed demonstration, parameter or hand is
relearned, never served stale.
"""

from __future__ import annotations

import hashlib
import json
import os
from pathlib import Path

from ddg.gm._params import GM1Params

__all__ = ["default_gm", "default_gm1", "default_gm2", "default_gm_key"]


def _cache_dir() -> Path:
    return Path(os.environ.get("DDG_CACHE", Path.home() / ".cache" / "ddg")) / "gm"


def _cache_key(hand: str, *param_dicts: dict) -> str:
    """Hash of the parameters, the shipped demonstration files and the hand's spec and MJCF."""
    from ddg.gm._demonstration import GRASP_TYPES
    from ddg.gm.demos import demonstration_path
    from ddg.hands import load_hand

    h = hashlib.sha256()
    for d in param_dicts:
        h.update(json.dumps(d, sort_keys=True).encode())
    for name in GRASP_TYPES:
        f = demonstration_path(name)
        h.update(f.name.encode())
        h.update(f.read_bytes())
    spec = load_hand(hand).spec
    for f in (spec.source, spec.mjcf):  # the contact models are link poses of this hand
        h.update(Path(f).read_bytes())
    return h.hexdigest()[:16]


def _key(name: str, hand: str, params: GM1Params | None = None, gm2_params=None) -> str:
    """The cache hash of GM ``name`` ("gm1" or "gm2") learned with these parameters."""
    from ddg.errors import ConfigError
    from ddg.gm._gm2_params import GM2Params

    params = params or GM1Params()
    if name == "gm1":
        return _cache_key(hand, params.to_dict())
    if name == "gm2":
        q = gm2_params or GM2Params()
        return _cache_key(hand, params.to_dict(), q.to_dict(), {"gm": 2})
    raise ConfigError(f"unknown generative model {name!r}; known: gm1, gm2")


def default_gm1(hand: str = "dlr2", params: GM1Params | None = None):
    """GM1 with a grasp model per shipped demonstration of ``hand`` (learned once, then cached)."""
    from ddg.gm._model import learn_grasp_model
    from ddg.gm._propose import GM1
    from ddg.gm.demos import load_demonstrations

    params = params or GM1Params()
    demos = load_demonstrations(hand)  # validates the files before anything is learned
    path = _cache_dir() / f"gm1-{hand}-{_key('gm1', hand, params)}.npz"
    if path.is_file():
        return GM1.load(path)
    models = [learn_grasp_model(d, params=params) for d in demos]
    gm = GM1(models, params)
    gm.save(path)
    return gm


def default_gm2(hand: str = "dlr2", params: GM1Params | None = None, gm2_params=None):
    """GM2 learned from the shipped demonstrations of ``hand`` (view models of each, clustered
    contact models; learned once, about half a minute, then cached like GM1)."""
    from ddg.gm._gm2 import GM2, learn_gm2
    from ddg.gm.demos import load_demonstrations

    demos = load_demonstrations(hand)
    path = _cache_dir() / f"gm2-{hand}-{_key('gm2', hand, params, gm2_params)}.npz"
    if path.is_file():
        return GM2.load(path)
    gm = learn_gm2(demos, hand, params, gm2_params)
    gm.save(path)
    return gm


def default_gm_key(name: str, hand: str = "dlr2") -> str:
    """The cache key of the shipped GM ``name`` (changes with its demonstrations, parameters
    and hand), without learning it."""
    return f"{name}-{_key(name, hand)}"


def default_gm(name: str, hand: str = "dlr2"):
    """The shipped generative model called ``name`` ("gm1" or "gm2") for ``hand``."""
    _key(name, hand)  # an unknown name is one ConfigError, before anything is learned
    return default_gm1(hand) if name == "gm1" else default_gm2(hand)
