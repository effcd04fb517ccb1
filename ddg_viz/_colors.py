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


def ramp_css(n: int = 5) -> str:
    """The ramp as a CSS linear-gradient (for colour bars)."""
    stops = ", ".join(
        f"rgb({int(r)},{int(g)},{int(b)}) {100 * k / (len(_RAMP) - 1):.0f}%"
        for k, (r, g, b) in enumerate(_RAMP)
    )
    return f"linear-gradient(to right, {stops})"


def colour_bar_html(label: str, lo: float, hi: float, fmt: str = "{:.3g}") -> str:
    """A small horizontal colour bar: the ramp from ``lo`` (left) to ``hi`` (right)."""
    return (
        '<div style="font-size:11px;line-height:14px">'
        f"<div>{label}</div>"
        f'<div style="height:10px;border-radius:2px;background:{ramp_css()}"></div>'
        f'<div style="display:flex;justify-content:space-between">'
        f"<span>{fmt.format(lo)}</span><span>{fmt.format(hi)}</span></div></div>"
    )


def outcome_legend_html() -> str:
    """Swatches naming the outcome colours (success, failure, collided, not simulated)."""
    names = {"success": "success", "failure": "failure", "collided": "collided", None: "unknown"}
    cells = "".join(
        f'<span style="display:inline-flex;align-items:center;gap:3px;margin-right:8px">'
        f'<span style="width:10px;height:10px;border-radius:2px;background:rgb{rgb}"></span>'
        f"{names[o]}</span>"
        for o, rgb in OUTCOME_RGB.items()
    )
    return f'<div style="font-size:11px">{cells}</div>'


def depth_rgb(z: np.ndarray) -> np.ndarray:
    """(H, W) depth (0 = no return) → (H, W, 3) uint8: near bright, far dark, holes black."""
    z = np.asarray(z, np.float64)
    ok = z > 0
    out = np.zeros((*z.shape, 3), np.uint8)
    if ok.any():
        lo, hi = np.percentile(z[ok], [1, 99])
        out[ok] = ramp(-z[ok], -hi, -lo)
    return out


def channels_rgb(img: np.ndarray) -> np.ndarray:
    """(H, W, C ≥ 3) float image → (H, W, 3) uint8, each channel stretched to its 1–99 %."""
    x = np.asarray(img, np.float64)[..., :3]
    out = np.zeros(x.shape, np.uint8)
    for c in range(3):
        v = x[..., c]
        lo, hi = np.percentile(v, [1, 99])
        out[..., c] = (np.clip((v - lo) / (hi - lo if hi > lo else 1.0), 0, 1) * 255).astype(
            np.uint8
        )
    return out
