"""A demonstration of one's own: waypoints on a scene, kept only after its trial succeeds.

The shipped demonstrations are scripted (``_recipes``); this is the path for a person who
brings a new object, grasp type or hand. The trial is the paper's (approach, close, lift, hold);
a grasp that does not succeed is refused, so a grasp model is never learned from a failed
demonstration. The object's cloud is captured from :data:`~ddg.gm.demos._build.N_VIEWS` views
as the shipped demonstrations' are. The pre-grasp configuration ``h^t_c`` (eq. 5–6) is the first
waypoint's joints unless given.

The demonstrated grasp (the last waypoint kept, whose links' contacts GM1's contact models are
learned from, §III) is the hand *as it held the object*: the trial's wrist and joints at the end
of its closing phase, the wrist carried back into the object's initial frame (the cloud's). The
paper demonstrates grasps with the fingers on the object; an authored grasp is often the open
pre-shape a few millimetres off the surface, whose links would teach no contact at all.
"""

from __future__ import annotations

import numpy as np

from ddg.errors import ConfigError, DdgError, known
from ddg.gm._demonstration import GRASP_TYPES, Demonstration
from ddg.gm.demos._build import _cloud

__all__ = ["APPROACH_M", "demo_waypoints", "record_demonstration"]

APPROACH_M = 0.1
"""How far back along the palm normal an authored approach starts, m (GM1's approach_distance)."""


def demo_waypoints(hand, grasp: np.ndarray, pregrasp: np.ndarray | None = None,
                   n_waypoints: int = 10) -> np.ndarray:  # fmt: skip
    """The approach of an authored grasp (7 + D): a straight line to it along the palm normal
    from :data:`APPROACH_M` back, the joints moving from ``pregrasp`` (default the hand's open
    pre-shape) to the grasp's, as GM1 builds its proposals' approaches."""
    from ddg.geometry import quat_to_matrix
    from ddg.sim import straight_approach

    g = np.asarray(grasp, np.float64)
    if g.shape != (7 + hand.n_joints,):
        raise ConfigError(f"grasp has shape {g.shape}; expected ({7 + hand.n_joints},)")
    q_start = hand.open_config if pregrasp is None else np.asarray(pregrasp, np.float64)
    normal = quat_to_matrix(g[3:7]) @ hand.palm_normal
    return straight_approach(g[:3], g[3:7], g[7:], normal, APPROACH_M, n_waypoints, q_start)


def record_demonstration(
    scene,
    obj,
    waypoints: np.ndarray,
    grasp_type_name: str,
    hand: str = "dlr2",
    *,
    pregrasp: np.ndarray | None = None,
    name: str | None = None,
    notes: str = "",
):
    """Run the trial of ``waypoints`` (W, 7 + D) world frame (the last row is the grasp) on
    ``scene`` (an :class:`ddg.objects.ObjectModel` ``obj``) with ``hand`` (a name or a spec
    path); returns ``(Demonstration, TrialResult)``. A failed trial is a DdgError naming its
    outcome and cause, and nothing is returned."""
    from ddg.hands import load_hand
    from ddg.sim import ObjectRecipe, simulate

    if grasp_type_name not in GRASP_TYPES:
        raise ConfigError(f"unknown grasp type {grasp_type_name!r}; known: {known(GRASP_TYPES)}")
    h = load_hand(hand)
    w = np.asarray(waypoints, np.float64)
    if w.ndim == 3 and len(w) == 1:
        w = w[0]
    if w.ndim != 2 or w.shape[1] != 7 + h.n_joints:
        raise ConfigError(
            f"waypoints have shape {w.shape}; expected (W, {7 + h.n_joints}) for hand {h.name!r}"
        )
    pre = w[0, 7:].copy() if pregrasp is None else np.asarray(pregrasp, np.float64)
    if pre.shape != (h.n_joints,):
        raise ConfigError(f"pregrasp has shape {pre.shape}; expected ({h.n_joints},)")
    target = ObjectRecipe.for_object(scene, obj, hand)
    result = simulate(target, w, grasp_type=GRASP_TYPES.index(grasp_type_name))
    if not result.success:
        raise DdgError(
            f"the demonstration's trial on {scene.scene_id} ended in {result.outcome} (cause "
            f"{result.cause}); only a successful demonstration is saved"
        )
    w = w.copy()
    w[-1] = contact_grasp(result.recording, w[-1])
    cloud, viewpoints, index = _cloud(scene, obj)
    drift = ", ".join("nan" if np.isnan(v) else f"{v:.3f}" for v in result.lift_drift)
    demo = Demonstration(
        name=name or f"{grasp_type_name}:{obj.object_id}",
        grasp_type=GRASP_TYPES.index(grasp_type_name),
        hand=h.name,
        object_id=obj.object_id,
        scene=scene.to_dict(),
        waypoints=w,
        pregrasp_config=pre,
        cloud=cloud,
        viewpoints=viewpoints,
        view_index=index,
        notes=(notes + ". " if notes else "")
        + f"trial outcome: {result.outcome} (cause {result.cause}; drift {drift})",
    )
    return demo, result


def contact_grasp(recording, fallback: np.ndarray) -> np.ndarray:
    """(7 + D) the hand at the end of a trial's closing phase (phase 1), its wrist expressed
    relative to the object's pose at the trial's start: the grasp as it held the object.
    ``fallback`` when the trial recorded no closing frame."""
    from ddg.geometry import invert, matrix_to_pose, pose_to_matrix

    if recording is None or not np.any(recording.phase == 1):
        return np.asarray(fallback, np.float64)
    k = int(np.flatnonzero(recording.phase == 1)[-1])
    T = lambda pose: pose_to_matrix(np.asarray(pose[:3], np.float64),  # noqa: E731
                                    np.asarray(pose[3:7], np.float64))  # fmt: skip
    T_wrist = (
        T(recording.object_pose[0]) @ invert(T(recording.object_pose[k])) @ T(recording.wrist[k])
    )
    p, q = matrix_to_pose(T_wrist)
    return np.concatenate([p, q, np.asarray(recording.joints[k], np.float64)])
