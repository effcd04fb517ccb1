"""A synthetic demonstration (test and benchmark fixture until the real ones exist).

A library can in a sampled scene, its cloud from a few captured views, and the scripted side power
grasp (``ddg.sim.power_grasp_for_cylinder``) with each finger closed until it is ``finger_gap``
from the can (so the finger links, not just the palm, carry contact models); the pre-grasp is the
open hand (every joint at its lower limit).
"""

from __future__ import annotations

import numpy as np

from ddg.capture import SceneCapture, capture_scene
from ddg.geometry import quat_to_matrix
from ddg.gm._demonstration import Demonstration
from ddg.hands import Hand, fk, link_meshes, load_hand
from ddg.objects import make_object
from ddg.scene import sample_scene
from ddg.sim import power_grasp_for_cylinder, straight_approach

__all__ = ["synthetic_can_demonstration"]


def _cylinder_sd(points: np.ndarray, centre: np.ndarray, radius: float, height: float):
    """Approximate signed distance (m) of (..., 3) points to an upright cylinder."""
    rel = points - centre
    rho = np.linalg.norm(rel[..., :2], axis=-1) - radius
    return np.maximum(rho, np.maximum(rel[..., 2] - height, -rel[..., 2]))


def _close_fingers(hand: Hand, grasp: np.ndarray, centre, radius, height, gap: float) -> np.ndarray:
    """Joints (D,) with each finger closed (fraction f of its closing motion) to ``gap`` m."""
    meshes = link_meshes(hand, "collision")
    verts = {n: np.asarray(m.vertices) for n, m in meshes.items()}
    fs = np.linspace(0.0, 1.0, 41)
    q = grasp[7:].copy()
    for finger, links in hand.finger_links.items():  # five fingers
        idx = [hand.joint_index(j) for j in hand.joint_names if j.startswith(finger + "_")]
        w = np.repeat(grasp[None], len(fs), axis=0)
        w[:, 7 + np.array(idx)] = np.clip(
            grasp[7 + np.array(idx)] + fs[:, None] * hand.close_amount[idx],
            hand.lower[idx], hand.upper[idx],
        )  # fmt: skip
        T = fk(hand, w)
        sd = np.full(len(fs), np.inf)
        for name in links:
            i = hand.links.index(name)
            p = np.einsum("fij,vj->fvi", T[:, i, :3, :3], verts[name]) + T[:, i, None, :3, 3]
            sd = np.minimum(sd, _cylinder_sd(p, centre, radius, height).min(axis=1))
        ok = np.flatnonzero(sd >= gap)
        best = fs[ok[-1]] if len(ok) else 0.0
        q[idx] = np.clip(grasp[7 + np.array(idx)] + best * hand.close_amount[idx],
                         hand.lower[idx], hand.upper[idx])  # fmt: skip
    return hand.apply_coupling(q)


def synthetic_can_demonstration(
    seed: int = 0,
    grasp_type: int = 6,
    n_views: int = 4,
    object_id: str = "can_000",
    finger_gap: float = 0.003,
    name: str | None = None,
) -> tuple[Demonstration, SceneCapture]:
    """A side power grasp of a library can, and the scene's capture (20 views).

    Args:
        seed: scene seed (``ddg.scene.sample_scene``).
        grasp_type: index into ``GRASP_TYPES`` (default 6, "power").
        n_views: the first kept views whose clouds make the demonstration's cloud.
        object_id: a library can (so ``ddg.sim.model_for_scene`` can rebuild the scene).
        finger_gap: distance at which each finger stops closing, m.
        name: demonstration name (default ``f"synthetic_{object_id}_{seed}"``).

    Returns:
        (demonstration, capture); views after the first ``n_views`` are unseen by the model.
    """
    hand = load_hand("dlr2")
    obj = make_object(object_id)
    scene = sample_scene(obj, seed)
    capture = capture_scene(scene, obj)
    ext = obj.mesh.extents * scene.scale
    radius, height = 0.5 * float(max(ext[0], ext[1])), float(ext[2])
    centre = np.asarray(scene.position, dtype=np.float64)
    yaw = float(np.arctan2(*(centre[:2] - capture.views[0].view.position[:2])[::-1]))
    scripted = power_grasp_for_cylinder(hand, centre, radius, height, approach_yaw=yaw)
    grasp = scripted[-1]
    q_grasp = _close_fingers(hand, grasp, centre, radius, height, finger_gap)
    q_pre = hand.lower.copy()
    normal = quat_to_matrix(grasp[3:7]) @ hand.palm_normal
    waypoints = straight_approach(grasp[:3], grasp[3:7], q_grasp, normal, 0.1, 10, q_pre)
    views = capture.views[:n_views]
    cloud = np.concatenate([v.cloud.points for v in views]).astype(np.float32)
    view_index = np.concatenate([np.full(len(v.cloud.points), i) for i, v in enumerate(views)])
    demo = Demonstration(
        name=name or f"synthetic_{object_id}_{seed}",
        grasp_type=grasp_type,
        hand=hand.name,
        object_id=object_id,
        scene=scene.to_dict(),
        waypoints=waypoints,
        pregrasp_config=q_pre,
        cloud=cloud,
        viewpoints=np.stack([v.view.position for v in views]),
        view_index=view_index.astype(np.int16),
        notes="synthetic: scripted side power grasp, fingers closed to 3 mm from the can",
    )
    return demo, capture
