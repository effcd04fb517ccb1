"""Differentiable batched forward kinematics in torch (same tree and maths as ``_fk.fk``)."""

from __future__ import annotations

from typing import TYPE_CHECKING

from ddg.errors import HandError
from ddg.hands._fk import check_waypoints_shape, kinematic_tree

if TYPE_CHECKING:
    import torch

    from ddg.hands._hand import Hand

__all__ = ["fk_torch"]


def _torch():
    try:
        import torch
    except ImportError as exc:
        raise HandError("fk_torch needs torch; pip install ddg[ml]") from exc
    return torch


def _quat_to_R(q: torch.Tensor) -> torch.Tensor:
    torch = _torch()
    q = q / q.norm(dim=-1, keepdim=True)
    w, x, y, z = q.unbind(-1)
    rows = [
        [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
        [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
        [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
    ]
    return torch.stack([torch.stack(r, -1) for r in rows], -2)


def fk_torch(hand: Hand, waypoints: torch.Tensor, all_bodies: bool = False) -> torch.Tensor:
    """Link poses T_world_link (..., L, 4, 4) for waypoints (..., 7+D) (m, wxyz, rad).

    Differentiable w.r.t. ``waypoints``; runs in the tensor's dtype (float32 or float64) and
    device. ``all_bodies`` returns every body of ``hand.body_names`` instead of ``hand.links``.
    """
    torch = _torch()
    w = torch.as_tensor(waypoints)
    if not w.is_floating_point():
        w = w.to(torch.float64)
    check_waypoints_shape(hand, tuple(w.shape))
    lead = w.shape[:-1]
    w = w.reshape(-1, w.shape[-1])
    tree = kinematic_tree(hand)
    kw = {"dtype": w.dtype, "device": w.device}
    R_local = torch.as_tensor(tree.R_local, **kw)
    t_local = torch.as_tensor(tree.t_local, **kw)
    eye = torch.eye(3, **kw)
    nb = len(tree.parent)
    Rs: list = [None] * nb
    ps: list = [None] * nb
    for b in range(nb):
        if b == 0:
            R, p = _quat_to_R(w[:, 3:7]), w[:, :3]
        else:
            Rp, pp = Rs[tree.parent[b]], ps[tree.parent[b]]
            R = Rp @ R_local[b]
            p = pp + Rp @ t_local[b]
        for _, wi, axis, anchor, q0 in tree.body_joints(b):
            a = torch.as_tensor(axis, **kw)
            c = torch.as_tensor(anchor, **kw)
            K = torch.zeros(3, 3, **kw)
            K[0, 1], K[0, 2], K[1, 2] = -a[2], a[1], -a[0]
            K = K - K.T
            th = (w[:, wi] - q0)[:, None, None]
            Rj = eye + torch.sin(th) * K + (1.0 - torch.cos(th)) * (K @ K)
            p = p + (R @ (c - Rj @ c)[..., None])[..., 0]
            R = R @ Rj
        Rs[b], ps[b] = R, p
    idx = range(nb) if all_bodies else tree.link_index.tolist()
    R_all = torch.stack([Rs[i] for i in idx], dim=1)
    p_all = torch.stack([ps[i] for i in idx], dim=1)
    top = torch.cat([R_all, p_all[..., None]], dim=-1)
    bottom = torch.zeros(*top.shape[:-2], 1, 4, **kw)
    bottom[..., 0, 3] = 1.0
    T = torch.cat([top, bottom], dim=-2)
    return T.reshape(*lead, len(idx), 4, 4)
