"""A generative model from any set of demonstrations, and the GM files ``ddg propose`` reads.

``learn_gm(demos, "gm1")`` learns one grasp model per demonstration (paper, "Model learning"),
``learn_gm(demos, "gm2")`` GM2's view models and clustered contact prototypes; both are for the
demonstrations' hand, which must be one. ``load_gm(path)`` reads a file either wrote (GM2's
meta says ``"format": "ddg-gm2"``; GM1's has no format key).
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from ddg.errors import ConfigError, DdgError, known
from ddg.gm._demonstration import Demonstration

__all__ = ["GM_KINDS", "learn_gm", "load_demo_dir", "load_gm"]

GM_KINDS = ("gm1", "gm2")


def load_demo_dir(folder: str | Path, hand: str | None = None) -> list[Demonstration]:
    """Every ``*.npz`` demonstration in ``folder`` (sorted by name), all of one hand (``hand``
    when given). A folder without demonstrations, a bad file or a mix of hands is one error."""
    folder = Path(folder)
    if not folder.is_dir():
        raise ConfigError(f"demonstration folder {folder} does not exist")
    files = sorted(folder.glob("*.npz"))
    if not files:
        raise ConfigError(f"{folder} holds no demonstration files (*.npz)")
    demos = [Demonstration.load(f) for f in files]
    hands = sorted({d.hand for d in demos})
    if hand is not None and hands != [hand]:
        raise ConfigError(
            f"{folder}: the demonstrations are for {known(hands)}, not for hand {hand!r}"
        )
    if len(hands) > 1:
        raise ConfigError(f"{folder} mixes demonstrations of hands {known(hands)}; use one hand")
    return demos


def learn_gm(demos: list[Demonstration], kind: str = "gm1", params=None):
    """GM1 (one grasp model per demonstration) or GM2 learned from ``demos``."""
    from ddg.gm._model import learn_grasp_model
    from ddg.gm._params import GM1Params
    from ddg.gm._propose import GM1

    if kind not in GM_KINDS:
        raise ConfigError(f"unknown generative model {kind!r}; known: {known(GM_KINDS)}")
    if not demos:
        raise ConfigError("a generative model needs at least one demonstration")
    hands = sorted({d.hand for d in demos})
    if len(hands) > 1:
        raise ConfigError(f"the demonstrations mix hands {known(hands)}; use one hand")
    params = params or GM1Params()
    if kind == "gm2":
        from ddg.gm._gm2 import learn_gm2

        return learn_gm2(demos, hands[0], params)
    return GM1([learn_grasp_model(d, params=params) for d in demos], params)


def load_gm(path: str | Path):
    """The GM1 or GM2 a ``save`` wrote to ``path`` (one DdgError for anything else)."""
    from ddg.gm._gm2 import GM2
    from ddg.gm._propose import GM1

    path = Path(path)
    if not path.is_file():
        raise ConfigError(f"generative model file {path} does not exist")
    try:
        with np.load(path, allow_pickle=False) as f:
            meta = json.loads(str(f["meta"])) if "meta" in f.files else None
    except (OSError, ValueError) as exc:
        raise DdgError(f"{path}: not a generative model file ({exc})") from exc
    if not isinstance(meta, dict):
        raise DdgError(f"{path}: not a generative model file (no meta)")
    return GM2.load(path) if meta.get("format") == "ddg-gm2" else GM1.load(path)
