"""Why an EM likes a grasp: the gradient of its success probability with respect to the wrist
pose and each joint, and an occlusion map over the view it reads (beyond the paper; the
paper's GA, §V-E, climbs the same gradient but never shows it).

**Pose saliency** (:func:`grasp_saliency`). The grasp is the EM's camera-frame waypoints
(W, 7 + D). A move of the grasp is a rigid motion of the whole planned path in the camera frame
— a translation ``t`` and a rotation ``ω`` (axis-angle) about the grasp's wrist position (the
last waypoint) — and an offset ``δ`` added to every waypoint's joints: the hand arrives by the
same path, shifted. ``∂p/∂t``, ``∂p/∂ω`` and ``∂p/∂δ`` at zero come from autograd through the
ranker's own differentiable objective (``EMRanker.objective`` / ``EMGRanker.objective``: the raw
camera-frame input through the EM's normalisation, as GA uses). :func:`move_grasp` applies such a
move (rotation by the unit quaternion ``normalise(1, ω/2)``, whose derivative at zero is the
exponential map's), so a small step along the gradient raises the score to first order.

**Occlusion map** (:func:`occlusion_map`; Zeiler & Fergus 2014, "Visualizing and understanding
convolutional networks"). A grid of cells over what the EM reads; the object evidence in one cell
is removed at a time and the cell's value is ``p − p_without_cell``: positive where the EM relies
on what it sees there for its estimate of success, negative where that evidence counts against.
Image EMs (EM1–EM3): 16-pixel cells of the 224 × 224 EM image, a cell set to the image's
per-channel mean (the paper's images show the table around the object, so no pixel value means
"nothing there"; a neutral patch, as Zeiler & Fergus's grey square). EM-G (cloud input): an
``n × n`` grid over the cloud's bounding box in the camera image, a cell's points dropped (its
distance field and z-buffer are rebuilt without them); cells without points are NaN.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch

from ddg.em._inputs import grasp_vector
from ddg.errors import ConfigError

__all__ = ["GraspSaliency", "OcclusionMap", "grasp_saliency", "move_grasp", "occlusion_map"]


@dataclass(frozen=True)
class GraspSaliency:
    """∂p/∂(move) of one grasp at zero move (camera frame); ``score`` is p itself."""

    score: float
    d_translation: np.ndarray  # (3,) per metre, camera frame
    d_rotation: np.ndarray  # (3,) per radian, axis in the camera frame, about ``centre``
    d_joints: np.ndarray  # (D,) per radian
    centre: np.ndarray  # (3,) the grasp's wrist position, camera frame

    def in_world(self, T_world_cam: np.ndarray) -> GraspSaliency:
        """The same gradient with its vectors (and centre) expressed in the world frame."""
        T = np.asarray(T_world_cam, np.float64)
        R = T[:3, :3]
        return GraspSaliency(
            self.score,
            R @ self.d_translation,
            R @ self.d_rotation,
            self.d_joints.copy(),
            R @ self.centre + T[:3, 3],
        )


def _quat_mul(a: torch.Tensor, b: torch.Tensor) -> torch.Tensor:
    aw, ax, ay, az = a.unbind(-1)
    bw, bx, by, bz = b.unbind(-1)
    return torch.stack(
        [
            aw * bw - ax * bx - ay * by - az * bz,
            aw * bx + ax * bw + ay * bz - az * by,
            aw * by - ax * bz + ay * bw + az * bx,
            aw * bz + ax * by - ay * bx + az * bw,
        ],
        -1,
    )


def _quat_matrix(q: torch.Tensor) -> torch.Tensor:
    w, x, y, z = q.unbind(-1)
    return torch.stack(
        [
            torch.stack([1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)]),
            torch.stack([2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)]),
            torch.stack([2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)]),
        ]
    )


def _moved(w: torch.Tensor, t: torch.Tensor, omega: torch.Tensor, dq: torch.Tensor):
    """Waypoints (W, 7 + D) moved by translation t, rotation ω about the last wrist, joints δ."""
    r = torch.cat([torch.ones(1, dtype=w.dtype), omega / 2])
    r = r / torch.linalg.norm(r)
    R = _quat_matrix(r)
    c = w[-1, :3].detach()
    pos = (w[:, :3] - c) @ R.T + c + t
    quat = _quat_mul(r.expand(len(w), 4), w[:, 3:7])
    return torch.cat([pos, quat, w[:, 7:] + dq], 1)


def _check(waypoints_cam) -> np.ndarray:
    w = np.asarray(waypoints_cam, np.float64)
    if w.ndim != 2 or w.shape[1] < 8:
        raise ConfigError(f"waypoints_cam has shape {w.shape}; expected (W, 7 + D)")
    return w


def move_grasp(waypoints_cam, t=None, omega=None, dq=None) -> np.ndarray:
    """The grasp moved as the module docstring defines (camera frame; zero where omitted)."""
    w = _check(waypoints_cam)

    def arg(v, n: int) -> torch.Tensor:
        return torch.as_tensor(np.zeros(n) if v is None else np.asarray(v, np.float64))

    with torch.no_grad():
        return _moved(torch.as_tensor(w), arg(t, 3), arg(omega, 3), arg(dq, w.shape[1] - 7)).numpy()


def grasp_saliency(objective, waypoints_cam, grasp_type: int, n_types: int = 10) -> GraspSaliency:
    """The score of one camera-frame grasp under ``objective`` (a ranker's
    ``objective(view)``) and its gradient w.r.t. the move of the module docstring."""
    w = torch.as_tensor(_check(waypoints_cam))
    d = w.shape[1] - 7
    t = torch.zeros(3, dtype=torch.float64, requires_grad=True)
    omega = torch.zeros(3, dtype=torch.float64, requires_grad=True)
    dq = torch.zeros(d, dtype=torch.float64, requires_grad=True)
    moved = _moved(w, t, omega, dq)
    onehot = torch.as_tensor(grasp_vector(w.numpy(), int(grasp_type), n_types)[0, w.numel() :])
    g = torch.cat([moved.reshape(-1), onehot.to(moved.dtype)])[None]
    p = objective(g.float())[0]
    gt, gr, gq = torch.autograd.grad(p, (t, omega, dq))
    return GraspSaliency(
        float(p.detach()),
        gt.numpy().copy(),
        gr.numpy().copy(),
        gq.numpy().copy(),
        w[-1, :3].numpy().copy(),
    )


@dataclass(frozen=True)
class OcclusionMap:
    """Per cell, ``p − p_without_cell`` (NaN: nothing to remove there)."""

    score: float
    drop: np.ndarray  # (R, C)
    space: str  # "em_image" (EM image pixels) or "camera" (camera image pixels)
    u_edges: np.ndarray  # (C + 1,) pixel column edges
    v_edges: np.ndarray  # (R + 1,) pixel row edges
    point_cell: np.ndarray | None = None  # (P,) flat cell of each cloud point (-1: none)

    def point_values(self) -> np.ndarray | None:
        """Each cloud point's cell value (NaN outside the grid); None for image EMs."""
        if self.point_cell is None:
            return None
        flat = self.drop.reshape(-1)
        out = np.full(len(self.point_cell), np.nan)
        ok = self.point_cell >= 0
        out[ok] = flat[self.point_cell[ok]]
        return out


def _image_map(ranker, image, grasp: np.ndarray, cell: int, batch: int) -> OcclusionMap:
    img = np.asarray(image, np.float32)
    if img.ndim != 3:
        raise ConfigError(f"EM image has shape {img.shape}; expected (224, 224, 3)")
    if img.shape[0] == 3 and img.shape[-1] != 3:
        img = np.moveaxis(img, 0, -1)
    h, w = img.shape[:2]
    bg = img.reshape(-1, img.shape[-1]).mean(0)
    p0 = float(ranker.score(ranker.image_features(img), grasp)[0])
    ue, ve = np.arange(0, w + cell, cell).clip(max=w), np.arange(0, h + cell, cell).clip(max=h)
    ue, ve = np.unique(ue), np.unique(ve)
    drop = np.full((len(ve) - 1, len(ue) - 1), np.nan)
    jobs = [(r, c) for r in range(len(ve) - 1) for c in range(len(ue) - 1)]
    for s in range(0, len(jobs), batch):
        part = jobs[s : s + batch]
        stack = np.repeat(img[None], len(part), 0)
        for k, (r, c) in enumerate(part):
            stack[k, ve[r] : ve[r + 1], ue[c] : ue[c + 1]] = bg
        feats = ranker.image_features(stack) if len(part) > 1 else [ranker.image_features(stack[0])]
        for (r, c), f in zip(part, feats, strict=True):
            drop[r, c] = p0 - float(ranker.score(f, grasp)[0])
    return OcclusionMap(p0, drop, "em_image", ue.astype(float), ve.astype(float))


def _cloud_map(ranker, view, grasp: np.ndarray, n: int) -> OcclusionMap:
    from ddg.em._emg import EMGInput

    pts = np.asarray(view.cloud_world, np.float64).reshape(-1, 3)
    T = np.asarray(view.T_world_cam, np.float64)
    k = view.intrinsics
    p_cam = (pts - T[:3, 3]) @ T[:3, :3]
    z = np.maximum(p_cam[:, 2], 1e-6)
    u = k.fx * p_cam[:, 0] / z + k.cx
    v = k.fy * p_cam[:, 1] / z + k.cy
    ue = np.linspace(u.min(), u.max() + 1e-6, n + 1)
    ve = np.linspace(v.min(), v.max() + 1e-6, n + 1)
    cu = np.clip(np.searchsorted(ue, u, side="right") - 1, 0, n - 1)
    cv = np.clip(np.searchsorted(ve, v, side="right") - 1, 0, n - 1)
    cell = cv * n + cu
    p0 = float(ranker.score(view, grasp)[0])
    drop = np.full(n * n, np.nan)
    for j in np.unique(cell):
        keep = cell != j
        if not keep.any():
            continue
        p = float(ranker.score(EMGInput(pts[keep], T, k), grasp)[0])
        drop[j] = p0 - p
    ranker.view_features(view)  # leave the ranker's one-view cache on the whole view
    return OcclusionMap(p0, drop.reshape(n, n), "camera", ue, ve, cell.astype(np.int64))


def occlusion_map(ranker, view, waypoints_cam, grasp_type: int, *, cell: int = 16,
                  grid: int = 8, batch: int = 16) -> OcclusionMap:  # fmt: skip
    """The occlusion map of one grasp on one view (module docstring). ``view`` is what the
    ranker reads: an EM image for an image EM (``ranker.view_input == "image"``), an
    :class:`~ddg.em.EMGInput` for EM-G. ``cell`` is the image EMs' cell size in pixels,
    ``grid`` EM-G's cells per side; ``batch`` occluded images share one trunk pass."""
    w = _check(waypoints_cam)
    n_types = getattr(ranker.config, "n_types", 10)
    g = grasp_vector(w, int(grasp_type), n_types)
    if getattr(ranker, "view_input", "image") == "cloud":
        if grid < 1:
            raise ConfigError(f"grid must be >= 1; got {grid}")
        return _cloud_map(ranker, view, g, int(grid))
    if cell < 1 or batch < 1:
        raise ConfigError(f"cell and batch must be >= 1; got {cell}, {batch}")
    return _image_map(ranker, view, g, int(cell), int(batch))
