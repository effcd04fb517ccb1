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

__all__ = ["default_gm1"]


def _cache_dir() -> Path:
    return Path(os.environ.get("DDG_CACHE", Path.home() / ".cache" / "ddg")) / "gm"


def default_gm1(hand: str = "dlr2", params: GM1Params | None = None):
    """GM1 with a grasp model per shipped demonstration of ``hand`` (learned once, then cached)."""
    from ddg.gm._demonstration import GRASP_TYPES
    from ddg.gm._model import learn_grasp_model
    from ddg.gm._propose import GM1
    from ddg.gm.demos import demonstration_path, load_demonstrations
    from ddg.hands import load_hand

    params = params or GM1Params()
    demos = load_demonstrations(hand)  # validates the files before anything is learned
    h = hashlib.sha256(json.dumps(params.to_dict(), sort_keys=True).encode())
    for name in GRASP_TYPES:
        f = demonstration_path(name)
        h.update(f.name.encode())
        h.update(f.read_bytes())
    spec = load_hand(hand).spec
    for f in (spec.source, spec.mjcf):  # the contact models are link poses of this hand
        h.update(Path(f).read_bytes())
    path = _cache_dir() / f"gm1-{hand}-{h.hexdigest()[:16]}.npz"
    if path.is_file():
        return GM1.load(path)
    models = [learn_grasp_model(d, params=params) for d in demos]
    gm = GM1(models, params)
    gm.save(path)
    return gm
