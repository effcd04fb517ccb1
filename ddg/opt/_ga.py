"""GA1-GA3: gradient ascent of the EM's success probability w.r.t. its grasp input."""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
import torch

from ddg.em import grasp_vector
from ddg.opt._config import GAConfig
from ddg.opt._progress import CancelFn, ProgressFn, report, stop_requested
from ddg.opt._result import TuneResult
from ddg.opt._start import check_start, joint_limits

__all__ = ["gradient_ascent"]


def _score_and_grad(objective, w: np.ndarray, grasp_type: int, n_types: int):
    g = torch.tensor(grasp_vector(w, grasp_type, n_types), requires_grad=True)
    s = objective(g)[0]
    (grad,) = torch.autograd.grad(s, g)
    k = w.size
    return float(s.detach()), grad[0, :k].reshape(w.shape).double().numpy()


def gradient_ascent(
    objective: Callable[[torch.Tensor], torch.Tensor],
    waypoints_cam: np.ndarray,
    grasp_type: int,
    hand,
    config: GAConfig | None = None,
    n_types: int = 10,
    *,
    progress: ProgressFn | None = None,
    cancel: CancelFn | None = None,
) -> TuneResult:
    """Tune a grasp by gradient ascent on ``objective`` (e.g. ``EMRanker.objective(view)``).

    Args:
        objective: differentiable f(grasp vectors (M, G) float32) → (M,) success probability;
            gradients are taken w.r.t. the raw camera-frame input (through the EM's
            normalisation).
        waypoints_cam: (W, 7+D) camera-frame start (m, wxyz, rad), e.g. the EM's top grasp.
        grasp_type: the grasp-type index (not tuned).
        hand: a ``Hand`` or a (lower (D,), upper (D,)) pair; joints are clamped to its limits.
        config: method and step sizes (default GA3 with the paper's values).
        progress: called with a :class:`ddg.opt.Progress` for each iterate once it is scored
            (iterate k's score comes with step k + 1's gradient, the last after the loop).
        cancel: asked before every step and after every report; True stops the run
            (``cancelled`` set, the iterates so far kept, the last one scored).

    Returns the 50 + 1 iterates and their scores; ``waypoints`` is the last iterate.
    """
    config = config or GAConfig()
    w = check_start(waypoints_cam)
    lo, hi = joint_limits(hand, w.shape[-1] - 7)
    move_pos = config.method in ("ga1", "ga3")
    move_joints = config.method in ("ga2", "ga3")
    path, scores, cancelled = [w.copy()], [], False
    for k in range(config.iterations):
        if stop_requested(cancel):
            cancelled = True
            break
        s, grad = _score_and_grad(objective, w, grasp_type, n_types)
        scores.append(s)
        report(progress, k, config.iterations, w, s)
        if stop_requested(cancel):  # asked while iterate k was scored: no step k + 1
            cancelled = True
            break
        w = w.copy()
        if move_pos:
            w[:, :3] += config.lr_position * grad[:, :3].mean(axis=0)
        if move_joints:
            w[:, 7:] = np.clip(w[:, 7:] + config.lr_joint * grad[:, 7:], lo, hi)
        path.append(w)
    if len(scores) < len(path):  # the last iterate is not scored yet
        with torch.no_grad():
            g = torch.tensor(grasp_vector(w, grasp_type, n_types))
            scores.append(float(objective(g)[0]))
        report(progress, len(path) - 1, config.iterations, w, scores[-1])
    return TuneResult(
        method=config.method,
        waypoints=w,
        grasp_type=int(grasp_type),
        path=np.stack(path),
        scores=np.asarray(scores),
        score=scores[-1],
        accepted=np.ones(len(path) - 1, bool),
        cancelled=cancelled,
    )
