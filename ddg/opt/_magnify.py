"""How far tuning moved a grasp, and the move magnified so that a viewer can show it.

The paper's step sizes move a grasp by fractions of a millimetre and a degree: drawn as it is,
an iterate covers the start. :func:`magnify` draws ``start + N · (iterate − start)`` instead —
positions and joints scaled linearly, the wrist rotation extrapolated along its geodesic (slerp
with t = N) — and :func:`displacement` gives the true move, for the readout beside the picture.
Both work on any frame's waypoints (a rigid change of frame commutes with them).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ddg.errors import ConfigError
from ddg.geometry import quat_angle, quat_slerp

__all__ = ["MAGNIFICATIONS", "Displacement", "displacement", "magnify", "suggest_magnification"]

#: The magnification factors a viewer offers (×1 is the true move).
MAGNIFICATIONS = (1, 10, 50, 200)


@dataclass(frozen=True)
class Displacement:
    """The move of the grasp (last) waypoint of each iterate from the start, (K+1,) each."""

    position_mm: np.ndarray
    """Wrist translation, mm."""
    rotation_deg: np.ndarray
    """Wrist rotation angle, degrees."""
    joint_deg: np.ndarray
    """Largest change of any joint, degrees."""

    @property
    def largest(self) -> float:
        """The largest of the three over all iterates (mm and degrees taken alike)."""
        m = [self.position_mm, self.rotation_deg, self.joint_deg]
        return float(max((float(np.max(a)) if len(a) else 0.0) for a in m))


def _check(start: np.ndarray, iterates: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    s = np.asarray(start, np.float64)
    it = np.asarray(iterates, np.float64)
    if s.ndim != 2 or s.shape[1] < 8 or it.shape[-2:] != s.shape:
        raise ConfigError(
            f"start {s.shape} and iterates {it.shape}: expected (W, 7+D) and (..., W, 7+D)"
        )
    return s, it


def magnify(
    start: np.ndarray,
    iterates: np.ndarray,
    factor: float,
    lower: np.ndarray | None = None,
    upper: np.ndarray | None = None,
) -> np.ndarray:
    """``start + factor · (iterate − start)`` of (..., W, 7+D) iterates, for drawing.

    Args:
        start: (W, 7+D) the original waypoints (m, wxyz, rad).
        iterates: (..., W, 7+D) tuned waypoints in the same frame.
        factor: N ≥ 1 (1 returns the iterates themselves).
        lower, upper: (D,) joint limits the magnified joints are clamped to (None: unclamped).
    """
    s, it = _check(start, iterates)
    if not np.isfinite(factor) or factor < 1:
        raise ConfigError(f"magnification {factor!r} must be a finite number >= 1")
    out = it.copy()
    out[..., :3] = s[:, :3] + factor * (it[..., :3] - s[:, :3])
    q0 = np.broadcast_to(s[:, 3:7], it[..., 3:7].shape)
    out[..., 3:7] = quat_slerp(q0, it[..., 3:7], factor)
    out[..., 7:] = s[:, 7:] + factor * (it[..., 7:] - s[:, 7:])
    if lower is not None or upper is not None:
        out[..., 7:] = np.clip(out[..., 7:], lower, upper)
    return out


def displacement(start: np.ndarray, iterates: np.ndarray) -> Displacement:
    """The true move of the grasp waypoint of (K+1, W, 7+D) iterates from ``start`` (W, 7+D)."""
    s, it = _check(start, iterates)
    it = it.reshape(-1, *s.shape)
    g0, g = s[-1], it[:, -1]
    return Displacement(
        position_mm=1000.0 * np.linalg.norm(g[:, :3] - g0[:3], axis=-1),
        rotation_deg=np.degrees(quat_angle(np.broadcast_to(g0[3:7], g[:, 3:7].shape), g[:, 3:7])),
        joint_deg=np.degrees(np.abs(g[:, 7:] - g0[7:]).max(axis=-1)),
    )


def suggest_magnification(
    moved: Displacement, visible: float = 25.0, factors: tuple[int, ...] = MAGNIFICATIONS
) -> int:
    """The smallest of ``factors`` that makes the largest move at least ``visible`` (mm or
    degrees; 25 mm is about a finger's length, 25° a clearly bent finger), else the largest."""
    big = moved.largest
    for f in sorted(factors):
        if f * big >= visible:
            return int(f)
    return int(max(factors))
