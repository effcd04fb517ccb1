"""EM-G: a hand-centric geometric evaluator (ours, beyond the paper's EM1-EM3).

The paper's EMs see the grasp as 280 numbers beside a depth image and must learn where the hand
is relative to the object. EM-G instead looks at the partial cloud *from the hand*: a fixed set
of basis points is sampled on the surface of every hand link (a basis-point-set encoding, as
FFHNet encodes clouds, but anchored on the hand); the grasp's forward kinematics places them in
the world, at the grasp waypoint (all links) and at two approach waypoints (the palm). At each
basis point three numbers are read from per-view caches:

* the distance to the view's object cloud (an EDT distance field on a 5 mm grid, trilinear);
* the height above the table (z = 0 is the table top, known in the world frame);
* the depth behind the visible surface along the camera ray (a z-buffer of the cloud): > 0 is
  occluded space the single view cannot see, < 0 is seen-free space.

With the grasp-waypoint joints (scaled to their limits) and the grasp-type one-hot, these go to
an MLP that outputs [failure, success] logits. The per-view caches are built once per view and
every candidate reads them (batched), and every step is differentiable in the grasp, so GA
tuning works through it. Inputs at the boundary are the same as EM1-EM3's: camera-frame grasp
vectors of the paired view (``ddg.em.grasp_vector``), so the viewer, ``ddg.opt`` and the
evaluation treat EM-G like the other EMs; only the view input differs (:class:`EMGInput`).
"""

from __future__ import annotations

import dataclasses
import hashlib
import threading
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import torch
import torch.nn.functional as F
from torch import nn

from ddg.errors import ConfigError

__all__ = ["EMG", "EMGConfig", "EMGInput", "EMGRanker", "EMGView", "emg_view"]

_FINGER_POINTS_SEED = 20261215


@dataclass(frozen=True)
class EMGConfig:
    """EM-G's structure and its per-view caches (defaults are ours; see the module docstring)."""

    hand: str = "dlr2"
    """Hand of the grasps."""
    joint_names: tuple[str, ...] = ()
    """The hand's joint names (checked on load)."""
    waypoint_dim: int = 27
    """7 + joints."""
    n_waypoints: int = 10
    """Waypoints per trajectory (paper: 10)."""
    n_types: int = 10
    """Grasp types (one-hot length)."""
    link_points: int = 16
    """Basis points per finger link."""
    palm_points: int = 48
    """Basis points on the palm."""
    approach_waypoints: tuple[int, ...] = (3, 6)
    """Waypoints (0-based) at which the palm's points are read too (the approach path)."""
    clip_m: float = 0.05
    """Distances, depths and heights are clipped to ±this (m)."""
    grid_m: float = 0.005
    """Edge of the distance-field voxel (m)."""
    margin_m: float = 0.12
    """Distance field extends this far past the cloud's bounds (m)."""
    zbuf_scale: float = 0.25
    """z-buffer resolution relative to the camera's (0.25: 160 × 120 for 640 × 480)."""
    hidden: tuple[int, ...] = (256, 128)
    """MLP widths."""
    dropout: float = 0.2
    """Dropout after each hidden layer."""
    members: int = 1
    """MLPs trained independently (own initialisation, balancing draws and dropout) whose
    success probabilities are averaged: a deep ensemble. 1 = a single MLP."""
    arch: str = "emg"
    preset: str = "lite"

    def __post_init__(self) -> None:
        if self.link_points < 1 or self.palm_points < 1 or not self.hidden:
            raise ConfigError("link_points, palm_points and hidden must be positive")
        if not 1 <= self.members <= 32:
            raise ConfigError(f"members {self.members} must be in 1..32")
        if any(not 0 <= w < self.n_waypoints for w in self.approach_waypoints):
            raise ConfigError(f"approach_waypoints {self.approach_waypoints} outside 0..9")
        object.__setattr__(self, "joint_names", tuple(self.joint_names))
        object.__setattr__(self, "approach_waypoints", tuple(self.approach_waypoints))
        object.__setattr__(self, "hidden", tuple(self.hidden))

    @property
    def grasp_dim(self) -> int:
        return self.n_waypoints * self.waypoint_dim + self.n_types

    @classmethod
    def for_hand(cls, hand, **kw) -> EMGConfig:
        return cls(hand=hand.name, joint_names=tuple(hand.joint_names),
                   waypoint_dim=hand.waypoint_dim, **kw)  # fmt: skip

    def to_dict(self) -> dict:
        return dataclasses.asdict(self)

    @classmethod
    def from_dict(cls, d: dict) -> EMGConfig:
        known = {f.name for f in dataclasses.fields(cls)}
        return cls(
            **{k: tuple(v) if isinstance(v, list) else v for k, v in d.items() if k in known}
        )


@dataclass(frozen=True)
class EMGInput:
    """One view as EM-G sees it: the segmented object cloud and the camera."""

    cloud_world: np.ndarray
    """(P, 3) object cloud, world frame (m)."""
    T_world_cam: np.ndarray
    """(4, 4) camera (OpenCV) → world."""
    intrinsics: object
    """The camera's ``ddg.sensing.Intrinsics``."""


@dataclass(frozen=True, eq=False)
class EMGView:
    """EM-G's per-view cache: distance field, z-buffer, camera."""

    df: torch.Tensor  # (1, 1, D, H, W) metres, clipped
    lo: torch.Tensor  # (3,) world position of voxel (0, 0, 0)
    size: torch.Tensor  # (3,) grid extent (m) along x, y, z
    zbuf: torch.Tensor  # (1, 1, h, w) z-depth of the nearest cloud point per pixel (m)
    T_world_cam: torch.Tensor  # (4, 4) float32
    K: torch.Tensor  # (4,) fx, fy, cx, cy at the z-buffer's resolution
    key: str


def emg_view(view: EMGInput, config: EMGConfig) -> EMGView:
    """Build the per-view caches of one view (about 10-30 ms for a 5 mm grid)."""
    from scipy import ndimage

    pts = np.asarray(view.cloud_world, np.float64).reshape(-1, 3)
    if len(pts) == 0:
        raise ConfigError("EM-G needs a non-empty object cloud")
    h = config.grid_m
    lo = pts.min(0) - config.margin_m
    dims = np.ceil((pts.max(0) + config.margin_m - lo) / h).astype(int) + 1
    occ = np.zeros(dims[::-1], bool)  # (z, y, x) as grid_sample reads (D, H, W)
    ijk = np.clip(np.round((pts - lo) / h).astype(int), 0, dims - 1)
    occ[ijk[:, 2], ijk[:, 1], ijk[:, 0]] = True
    df = ndimage.distance_transform_edt(~occ, sampling=h).astype(np.float32)
    df = np.minimum(df, config.clip_m)
    T = np.asarray(view.T_world_cam, np.float64)
    intr = view.intrinsics
    s = config.zbuf_scale
    w_z, h_z = max(1, int(round(intr.width * s))), max(1, int(round(intr.height * s)))
    p_cam = (pts - T[:3, 3]) @ T[:3, :3]
    z = p_cam[:, 2]
    front = z > 1e-6
    u = np.floor((intr.fx * p_cam[front, 0] / z[front] + intr.cx) * s).astype(int)
    v = np.floor((intr.fy * p_cam[front, 1] / z[front] + intr.cy) * s).astype(int)
    inside = (u >= 0) & (u < w_z) & (v >= 0) & (v < h_z)
    zbuf = np.full((h_z, w_z), np.inf)
    np.minimum.at(zbuf, (v[inside], u[inside]), z[front][inside])
    zbuf = ndimage.minimum_filter(zbuf, size=3)  # close the gaps between voxel-sampled points
    # no object along the ray: all seen free; a background just past the object keeps the
    # bilinear read-out near silhouettes from jumping by metres
    zbuf[~np.isfinite(zbuf)] = float(z.max()) + 2.0 * config.clip_m
    key = hashlib.sha1(np.ascontiguousarray(pts, np.float32).tobytes() + T.tobytes()).hexdigest()
    return EMGView(
        df=torch.from_numpy(df)[None, None],
        lo=torch.as_tensor(lo, dtype=torch.float32),
        size=torch.as_tensor((dims - 1) * h, dtype=torch.float32),
        zbuf=torch.as_tensor(zbuf, dtype=torch.float32)[None, None],
        T_world_cam=torch.tensor(T, dtype=torch.float32),
        K=torch.tensor([intr.fx * s, intr.fy * s, intr.cx * s, intr.cy * s], dtype=torch.float32),
        key=key,
    )


def _basis_points(hand, config: EMGConfig) -> tuple[np.ndarray, np.ndarray]:
    """(B, 3) link-frame basis points and (B,) their link index, sampled on the collision
    surface of every link, spread by farthest-point sampling (deterministic)."""
    import trimesh

    from ddg.hands._meshes import link_meshes

    meshes = link_meshes(hand, "collision")
    rng = np.random.default_rng(_FINGER_POINTS_SEED)
    pts, link = [], []
    for li, name in enumerate(hand.links):
        m = meshes.get(name)
        if m is None or len(m.faces) == 0:
            continue
        k = config.palm_points if name == hand.root else config.link_points
        dense, _ = trimesh.sample.sample_surface(m, 40 * k, seed=int(rng.integers(1 << 31)))
        chosen = [0]
        d = np.linalg.norm(dense - dense[0], axis=1)
        for _ in range(k - 1):
            chosen.append(int(np.argmax(d)))
            d = np.minimum(d, np.linalg.norm(dense - dense[chosen[-1]], axis=1))
        pts.append(dense[chosen])
        link.extend([li] * k)
    return np.concatenate(pts).astype(np.float32), np.asarray(link, np.int64)


def _quat_mul(a: torch.Tensor, b: torch.Tensor) -> torch.Tensor:
    aw, ax, ay, az = a.unbind(-1)
    bw, bx, by, bz = b.unbind(-1)
    w = aw * bw - ax * bx - ay * by - az * bz
    x = aw * bx + ax * bw + ay * bz - az * by
    y = aw * by - ax * bz + ay * bw + az * bx
    z = aw * bz + ax * by - ay * bx + az * bw
    return torch.stack([w, x, y, z], -1)


def _matrix_to_quat(R: torch.Tensor) -> torch.Tensor:
    from ddg.geometry import matrix_to_quat

    return torch.as_tensor(matrix_to_quat(R.detach().cpu().numpy().astype(np.float64)),
                           dtype=R.dtype)  # fmt: skip


def _mlp(n_in: int, config: EMGConfig) -> nn.Sequential:
    layers: list[nn.Module] = []
    width = n_in
    for h in config.hidden:
        layers += [nn.Linear(width, h), nn.ReLU(inplace=True), nn.Dropout(config.dropout)]
        width = h
    layers.append(nn.Linear(width, 2))
    return nn.Sequential(*layers)


class MemberMean(nn.Module):
    """An ensemble's output: the log of its members' mean class probabilities (logits whose
    softmax is that mean), differentiable for GA."""

    def __init__(self, members: list[nn.Module]) -> None:
        super().__init__()
        self.members = nn.ModuleList(members)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        logp = torch.stack([F.log_softmax(m(x), -1) for m in self.members])
        return torch.logsumexp(logp, 0) - float(np.log(len(self.members)))


class EMG(nn.Module):
    """EM-G (see the module docstring). ``forward(view, grasp)`` → (M, 2) logits."""

    def __init__(self, config: EMGConfig) -> None:
        super().__init__()
        from ddg.hands import load_hand

        self.config = config
        self.hand = load_hand(config.hand)
        pts, link = _basis_points(self.hand, config)
        self.register_buffer("basis", torch.from_numpy(pts))
        self.register_buffer("basis_link", torch.from_numpy(link))
        self.palm_link = self.hand.links.index(self.hand.root)
        self.register_buffer("palm_rows", torch.from_numpy(np.flatnonzero(link == self.palm_link)))
        lower = torch.as_tensor(self.hand.lower, dtype=torch.float32)
        upper = torch.as_tensor(self.hand.upper, dtype=torch.float32)
        self.register_buffer("q_lo", lower)
        self.register_buffer("q_span", torch.clamp(upper - lower, min=1e-6))
        n_points = len(pts) + len(config.approach_waypoints) * int(len(self.palm_rows))
        self.n_features = 3 * n_points + self.hand.n_joints + config.n_types + 9
        mlps = [_mlp(self.n_features, config) for _ in range(config.members)]
        self.mlp = mlps[0] if config.members == 1 else MemberMean(mlps)

    def world_waypoints(self, view: EMGView, grasp: torch.Tensor) -> torch.Tensor:
        """Camera-frame grasp vectors (M, G) → world waypoints (M, W, 7 + D), differentiable."""
        c = self.config
        if grasp.ndim != 2 or grasp.shape[1] != c.grasp_dim:
            raise ConfigError(
                f"grasps have shape {tuple(grasp.shape)}; expected (M, {c.grasp_dim})"
            )
        w = grasp[:, : c.n_waypoints * c.waypoint_dim].reshape(-1, c.n_waypoints, c.waypoint_dim)
        T = view.T_world_cam.to(grasp)
        q_R = _matrix_to_quat(T[:3, :3]).to(grasp)
        p = w[..., :3] @ T[:3, :3].T + T[:3, 3]
        q = _quat_mul(q_R.expand_as(w[..., 3:7]), w[..., 3:7])
        q = q / q.norm(dim=-1, keepdim=True).clamp(min=1e-9)
        return torch.cat([p, q, w[..., 7:]], -1)

    def features(self, view: EMGView, grasp: torch.Tensor) -> torch.Tensor:
        """(M, n_features) EM-G inputs of camera-frame grasp vectors on one view."""
        from ddg.hands import fk_torch

        c = self.config
        ww = self.world_waypoints(view, grasp)
        last = c.n_waypoints - 1
        # one FK pass over the grasp waypoint and the approach waypoints: (M, 1 + A, L, 4, 4)
        T_all = fk_torch(self.hand, ww[:, [last, *c.approach_waypoints]])
        T_links = T_all[:, 0]
        T_b = T_links[:, self.basis_link]  # (M, B, 4, 4)
        pts = [(T_b[..., :3, :3] @ self.basis[None, :, :, None])[..., 0] + T_b[..., :3, 3]]
        palm = self.basis[self.palm_rows]
        for a in range(len(c.approach_waypoints)):
            T_p = T_all[:, 1 + a, self.palm_link]  # (M, 4, 4)
            pts.append(
                (T_p[:, None, :3, :3] @ palm[None, :, :, None])[..., 0] + T_p[:, None, :3, 3]
            )
        P = torch.cat(pts, 1)  # (M, N, 3) world
        clip = c.clip_m
        g = (P - view.lo) / view.size * 2.0 - 1.0  # grid_sample's (x, y, z) in [-1, 1]
        dist = F.grid_sample(view.df, g[None, :, :, None, :], mode="bilinear",
                             padding_mode="border", align_corners=True)[0, 0, :, :, 0]  # fmt: skip
        height = P[..., 2].clamp(-clip, clip)
        Tw = view.T_world_cam
        p_cam = (P - Tw[:3, 3]) @ Tw[:3, :3]
        z = p_cam[..., 2].clamp(min=1e-3)
        fx, fy, cx, cy = view.K
        hz, wz = view.zbuf.shape[-2:]
        u = (fx * p_cam[..., 0] / z + cx) / max(wz - 1, 1) * 2.0 - 1.0
        v = (fy * p_cam[..., 1] / z + cy) / max(hz - 1, 1) * 2.0 - 1.0
        z_obs = F.grid_sample(view.zbuf, torch.stack([u, v], -1)[None], mode="bilinear",
                              padding_mode="border", align_corners=True)[0, 0]  # fmt: skip
        behind = (p_cam[..., 2] - z_obs).clamp(-clip, clip)
        joints = (ww[:, last, 7:] - self.q_lo) / self.q_span
        types = grasp[:, c.n_waypoints * c.waypoint_dim :]
        R_palm = T_links[:, self.palm_link, :3, :3].reshape(-1, 9)
        return torch.cat([dist / clip, height / clip, behind / clip, joints, types, R_palm], 1)

    def forward(self, view: EMGView, grasp: torch.Tensor) -> torch.Tensor:
        return self.mlp(self.features(view, grasp))

    def head(self, features: torch.Tensor) -> torch.Tensor:
        """Logits from precomputed :meth:`features` (training reads them from a cache)."""
        return self.mlp(features)


class EMGRanker:
    """EMRanker's interface for EM-G: per-view caches once, candidates scored in batches.

    ``view`` arguments are an :class:`EMGInput` (or a built :class:`EMGView`); grasps are
    camera-frame grasp vectors (M, G) or camera-frame waypoints (M, W, 7 + D) with types.
    """

    view_input = "cloud"
    """What the ranker reads from a view: its cloud and camera (EM1-EM3 read the EM image)."""

    def __init__(self, model: EMG, config: EMGConfig | None = None, batch_size: int = 1000):
        if batch_size < 1:
            raise ConfigError(f"batch_size must be >= 1; got {batch_size}")
        self.model = model.eval()
        self.config = config or model.config
        self.batch_size = batch_size
        self._cache: EMGView | None = None
        self._lock = threading.Lock()

    def clear_cache(self) -> None:
        with self._lock:
            self._cache = None

    def view_features(self, view) -> EMGView:
        """The per-view caches of ``view`` (the last one is kept)."""
        if isinstance(view, EMGView):
            return view
        built = emg_view(view, self.config)
        with self._lock:
            if self._cache is None or self._cache.key != built.key:
                self._cache = built
            return self._cache

    image_features = view_features  # the name the viewer's scorers call

    def _grasps(self, grasps, grasp_types) -> torch.Tensor:
        from ddg.em._inputs import grasp_vector

        g = grasps.detach().cpu().numpy() if torch.is_tensor(grasps) else np.asarray(grasps)
        if g.ndim == 3:
            if grasp_types is None:
                raise ConfigError("grasps given as (M, W, 7+D) waypoints need grasp_types (M,)")
            g = grasp_vector(g, grasp_types, self.config.n_types)
        return torch.as_tensor(g, dtype=torch.float32)

    @torch.no_grad()
    def score(self, view, grasps, grasp_types=None) -> np.ndarray:
        """(M,) success probabilities of camera-frame grasps on one view."""
        v = self.view_features(view)
        g = self._grasps(grasps, grasp_types)
        out = [torch.softmax(self.model(v, g[s : s + self.batch_size]), -1)[:, 1]
               for s in range(0, len(g), self.batch_size)]  # fmt: skip
        return torch.cat(out).numpy() if out else np.zeros(0, np.float32)

    def rank(self, view, grasps, grasp_types=None) -> tuple[np.ndarray, np.ndarray]:
        s = self.score(view, grasps, grasp_types)
        return np.argsort(-s, kind="stable"), s

    def objective(self, view) -> Callable[[torch.Tensor], torch.Tensor]:
        """Differentiable f(camera-frame grasp vectors (M, G)) → (M,) success probability."""
        v = self.view_features(view)

        def fn(g: torch.Tensor) -> torch.Tensor:
            return torch.softmax(self.model(v, g.float()), -1)[:, 1]

        return fn
