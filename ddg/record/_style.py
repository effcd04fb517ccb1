"""Entity names and colours shared by the loggers."""

from __future__ import annotations

import numpy as np

__all__ = ["OUTCOME_COLORS", "diverging_rgb", "rank_name", "score_colors", "view_name"]

#: RGBA per trial outcome (unknown → grey).
OUTCOME_COLORS = {
    "success": (46, 160, 67, 255),
    "failure": (214, 39, 40, 255),
    "collided": (255, 140, 0, 255),
    None: (150, 150, 150, 255),
}

# A few stops of a perceptual blue→yellow ramp (viridis-like), interpolated linearly.
_RAMP = np.array(
    [[68, 1, 84], [59, 82, 139], [33, 145, 140], [94, 201, 98], [253, 231, 37]], np.float64
)


def rank_name(rank: int, n: int) -> str:
    """``rank_03``: zero-padded so the viewer's entity tree sorts by rank (n = ranks in all)."""
    width = max(2, len(str(max(n - 1, 0))))
    return f"rank_{rank:0{width}d}"


def view_name(view_id: int) -> str:
    return f"view_{int(view_id):02d}"


def score_colors(scores: np.ndarray, alpha: int = 255) -> np.ndarray:
    """(M,) scores → (M, 4) uint8 colours, min→blue, max→yellow (NaN → grey)."""
    s = np.asarray(scores, np.float64)
    out = np.full((len(s), 4), (150, 150, 150, alpha), np.uint8)
    ok = np.isfinite(s)
    if not ok.any():
        return out
    lo, hi = s[ok].min(), s[ok].max()
    u = (s[ok] - lo) / (hi - lo) if hi > lo else np.ones(ok.sum())
    x = u * (len(_RAMP) - 1)
    i = np.minimum(x.astype(int), len(_RAMP) - 2)
    f = (x - i)[:, None]
    out[ok, :3] = np.round(_RAMP[i] * (1 - f) + _RAMP[i + 1] * f).astype(np.uint8)
    return out


def diverging_rgb(v: np.ndarray, scale: float) -> np.ndarray:
    """Blue (< 0) – light grey (0) – red (> 0) uint8 colours of ``v / scale``; NaN is dark grey
    (saliency: red raises the EM's score, blue lowers it)."""
    v = np.asarray(v, np.float64)
    x = np.clip(np.nan_to_num(v) / max(scale, 1e-9), -1, 1)[..., None]
    grey, red, blue = np.array([225, 225, 225]), np.array([215, 40, 30]), np.array([30, 80, 215])
    out = np.where(x >= 0, grey + x * (red - grey), grey - x * (blue - grey))
    out[~np.isfinite(v)] = (90, 90, 90)
    return out.astype(np.uint8)
