"""Colour maps for layers: scalar → RGB uint8, categorical outcome colours."""

from __future__ import annotations

import numpy as np

OUTCOME_RGB = {
    "success": (46, 160, 67),
    "failure": (215, 58, 73),
    "collided": (240, 160, 30),
    None: (150, 150, 150),
}

# viridis-like anchors, enough for a readable ramp without matplotlib
_RAMP = np.array(
    [[68, 1, 84], [59, 82, 139], [33, 145, 140], [94, 201, 98], [253, 231, 37]], np.float64
)


def ramp(values: np.ndarray, lo: float | None = None, hi: float | None = None) -> np.ndarray:
    """(N,) scalars → (N, 3) uint8 on a viridis-like ramp; NaN → grey."""
    v = np.asarray(values, np.float64)
    ok = np.isfinite(v)
    if not ok.any():
        return np.full((len(v), 3), 150, np.uint8)
    lo = float(np.min(v[ok])) if lo is None else lo
    hi = float(np.max(v[ok])) if hi is None else hi
    u = np.clip((v - lo) / (hi - lo if hi > lo else 1.0), 0.0, 1.0)
    x = np.where(ok, u, 0.0) * (len(_RAMP) - 1)
    i = np.minimum(x.astype(int), len(_RAMP) - 2)
    f = (x - i)[:, None]
    rgb = _RAMP[i] * (1 - f) + _RAMP[i + 1] * f
    rgb[~ok] = 150
    return rgb.astype(np.uint8)


def normal_rgb(normals: np.ndarray) -> np.ndarray:
    """(N, 3) unit normals → (N, 3) uint8, the usual (n + 1) / 2 encoding; NaN → grey."""
    n = np.nan_to_num(np.asarray(normals, np.float64), nan=0.0)
    return ((n + 1.0) * 127.5).clip(0, 255).astype(np.uint8)


def outcome_rgb(outcomes) -> np.ndarray:
    """Outcome strings (or None) → (N, 3) uint8."""
    return np.array([OUTCOME_RGB.get(o, OUTCOME_RGB[None]) for o in outcomes], np.uint8).reshape(
        -1, 3
    )
