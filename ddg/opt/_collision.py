"""The default table check for tuners: hand link origins and link points below z = 5 mm."""

from __future__ import annotations

import numpy as np

from ddg.em import to_world_frame
from ddg.errors import ConfigError
from ddg.hands import fk, link_meshes

__all__ = ["TableCollision"]


class TableCollision:
    """``collides(waypoints_cam (W, 7+D)) -> bool``: does any waypoint of the path put a hand
    link origin or one of its sampled collision-mesh points below ``z_min`` (world, m)?

    Args:
        hand: a ``ddg.hands.Hand``.
        T_world_cam: (4, 4) camera → world transform of the view the waypoints are in.
        z_min: height of the forbidden half-space top, m (table top at z = 0).
        points_per_link: collision-mesh vertices sampled per link (evenly by index).
    """

    def __init__(
        self, hand, T_world_cam: np.ndarray, z_min: float = 0.005, points_per_link: int = 32
    ):
        T = np.asarray(T_world_cam, dtype=np.float64)
        if T.shape != (4, 4):
            raise ConfigError(f"T_world_cam must be (4, 4); got {T.shape}")
        if points_per_link < 0:
            raise ConfigError(f"points_per_link must be >= 0; got {points_per_link}")
        self.hand, self.T_world_cam, self.z_min = hand, T, float(z_min)
        meshes = link_meshes(hand, "collision")
        pts = []
        for name in hand.links:
            v = np.asarray(meshes[name].vertices, dtype=np.float64)
            if len(v) > points_per_link:
                v = v[np.linspace(0, len(v) - 1, points_per_link).astype(int)]
            pts.append(
                np.concatenate([np.zeros((1, 3)), v]) if points_per_link else np.zeros((1, 3))
            )
        n = max(len(p) for p in pts)
        # Pad each link's points by repeating its origin so one batched transform covers all.
        self._pts = np.stack([np.concatenate([p, np.zeros((n - len(p), 3))]) for p in pts])

    def batch(self, waypoints_cam: np.ndarray) -> np.ndarray:
        """(K,) bool for paths (K, W, 7+D) in the camera frame."""
        w = np.asarray(waypoints_cam, dtype=np.float64)
        if w.ndim == 2:
            w = w[None]
        w_world = to_world_frame(w, self.T_world_cam)
        T = fk(self.hand, w_world)  # (K, W, L, 4, 4)
        z = np.einsum("kwlj,lpj->kwlp", T[..., 2, :3], self._pts) + T[..., 2, 3][..., None]
        low = (z < self.z_min).reshape(len(w), -1).any(axis=1)
        return low | (w_world[..., 2] < self.z_min).any(axis=1)

    def __call__(self, waypoints_cam: np.ndarray) -> bool:
        return bool(self.batch(waypoints_cam)[0])
