"""Many trials over worker processes, and trials from a grasp file (the CLI's entry point).

Workers are started with the 'spawn' method (a forked MuJoCo/OpenGL state is not safe to share);
each worker builds and caches its own compiled models, so jobs that share a scene should be
submitted together (they land in the same chunk and reuse the model).
"""

from __future__ import annotations

import json
import multiprocessing as mp
from collections import Counter
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ddg.errors import ConfigError, HandError
from ddg.sim._config import TrialConfig
from ddg.sim._recipe import ObjectRecipe, resolve_target
from ddg.sim._trial import TrialResult, simulate

__all__ = ["TrialJob", "load_grasps", "simulate_from_file", "simulate_many"]


@dataclass(frozen=True)
class TrialJob:
    """One trial for :func:`simulate_many` (picklable).

    Attributes:
        target: a :class:`ddg.scene.Scene` or an :class:`ObjectRecipe`.
        waypoints: (W, 7+D) grasp trajectory in the world frame.
        grasp_type: grasp type index, or None.
        config: trial settings (None: the ``config`` given to simulate_many).
    """

    target: object
    waypoints: np.ndarray
    grasp_type: int | None = None
    config: TrialConfig | None = None


def _as_job(job) -> TrialJob:
    if isinstance(job, TrialJob):
        return job
    if isinstance(job, tuple) and len(job) in (2, 3):
        return TrialJob(*job)
    raise ConfigError(
        f"a job must be a TrialJob or a (target, waypoints[, grasp_type]) tuple; got {job!r:.80}"
    )


def _run(args: tuple[TrialJob, TrialConfig]) -> TrialResult:
    job, default = args
    return simulate(job.target, job.waypoints, job.config or default, grasp_type=job.grasp_type)


def _progress_bar(total: int, enabled: bool):
    if not enabled:
        return None
    from tqdm.auto import tqdm

    return tqdm(total=total, unit="trial", desc="trials", smoothing=0.1)


def simulate_many(
    jobs,
    workers: int = 1,
    progress: bool = True,
    config: TrialConfig | None = None,
    chunksize: int | None = None,
) -> list[TrialResult]:
    """Run many trials; results come back in the order of ``jobs``.

    Args:
        jobs: iterable of :class:`TrialJob` or ``(target, waypoints[, grasp_type])`` tuples.
        workers: worker processes; 1 (or 0) runs in this process.
        progress: show a tqdm bar with trials/s and the outcome counts.
        config: trial settings for jobs without their own.
        chunksize: jobs per worker task (default: enough for ~4 tasks per worker); consecutive
            jobs on one scene share a chunk, so a worker compiles that scene once.
    """
    jobs = [_as_job(j) for j in jobs]
    config = config or TrialConfig()
    if workers < 0:
        raise ConfigError(f"workers must be >= 0; got {workers}")
    from ddg.sim._assembly import SimModel

    if workers > 1 and any(isinstance(j.target, SimModel) for j in jobs):
        raise ConfigError(
            "a SimModel cannot be sent to worker processes; give a Scene or an ObjectRecipe, "
            "or use workers=1"
        )
    bar = _progress_bar(len(jobs), progress)
    counts: Counter[str] = Counter()
    results: list[TrialResult] = []

    def tick(r: TrialResult) -> None:
        results.append(r)
        counts[r.cause or r.outcome] += 1
        if bar is not None:
            bar.update(1)
            bar.set_postfix_str(", ".join(f"{k} {v}" for k, v in sorted(counts.items())))

    try:
        if workers <= 1 or len(jobs) <= 1:
            for job in jobs:
                tick(_run((job, config)))
        else:
            size = chunksize or max(1, len(jobs) // (4 * workers))
            # Executor workers are not daemonic, so they may start the guarded CoACD child
            # process that a cold convex-part cache needs (a Pool worker may not).
            ctx = mp.get_context("spawn")
            with ProcessPoolExecutor(workers, mp_context=ctx) as ex:
                for r in ex.map(_run, [(j, config) for j in jobs], chunksize=size):
                    tick(r)
    finally:
        if bar is not None:
            bar.close()
    return results


def _bad_shape(path: Path, shape, dim: int) -> HandError:
    return HandError(
        f"{path}: waypoints have shape {tuple(shape)}; expected (N, W, {dim}) = N grasps of W "
        f"waypoints, each position (3) + wxyz quaternion (4) + {dim - 7} joints"
    )


def load_grasps(path: str | Path, dim: int) -> tuple[np.ndarray, np.ndarray | None]:
    """Read grasps from ``.npz`` (``waypoints`` (N, W, dim), optional ``grasp_type`` (N,)) or
    ``.json`` (``{"waypoints": [...], "grasp_type": [...]}`` or a list of such objects, one per
    grasp). Returns waypoints (N, W, dim) float64 and grasp types (N,) int64 or None."""
    path = Path(path)
    if not path.is_file():
        raise ConfigError(f"grasp file {str(path)!r} not found")
    suffix = path.suffix.lower()
    if suffix == ".npz":
        with np.load(path, allow_pickle=False) as f:
            if "waypoints" not in f:
                raise ConfigError(f"{path}: no 'waypoints' array; found {sorted(f.files)}")
            w = np.asarray(f["waypoints"])
            gt = np.asarray(f["grasp_type"]) if "grasp_type" in f else None
    elif suffix == ".json":
        try:
            raw = json.loads(path.read_text())
        except json.JSONDecodeError as exc:
            raise ConfigError(f"{path}: not valid JSON: {exc}") from exc
        if isinstance(raw, list):
            raw = {
                "waypoints": [g.get("waypoints") if isinstance(g, dict) else g for g in raw],
                "grasp_type": [g.get("grasp_type") if isinstance(g, dict) else None for g in raw],
            }
        if not isinstance(raw, dict) or "waypoints" not in raw:
            raise ConfigError(f"{path}: expected an object with 'waypoints' or a list of them")
        try:
            w = np.asarray(raw["waypoints"], dtype=np.float64)
        except (TypeError, ValueError):
            shape = np.shape(np.asarray(raw["waypoints"], dtype=object))
            raise _bad_shape(path, shape, dim) from None
        types = raw.get("grasp_type")
        gt = None if types is None or all(t is None for t in types) else np.asarray(types)
    else:
        raise ConfigError(f"grasp file {str(path)!r}: unknown extension; expected .npz or .json")
    if w.ndim == 2 and w.shape[-1] == dim:
        w = w[None]
    if w.ndim != 3 or w.shape[-1] != dim or w.shape[0] == 0 or w.shape[1] == 0:
        raise _bad_shape(path, w.shape, dim)
    if gt is not None:
        if gt.shape != (len(w),) or not np.issubdtype(gt.dtype, np.integer):
            raise ConfigError(
                f"{path}: grasp_type has shape {gt.shape} and dtype {gt.dtype}; expected "
                f"({len(w)},) integers"
            )
        gt = gt.astype(np.int64)
    return w.astype(np.float64), gt


def simulate_from_file(
    target,
    grasps_path: str | Path,
    config: TrialConfig | None = None,
    workers: int = 1,
    progress: bool = False,
    **mesh_args,
) -> list[TrialResult]:
    """Run every grasp of a grasp file on one scene.

    Args:
        target: a Scene, an ObjectRecipe, a SimModel, or the path of a mesh file (object frame:
            upright, base at z = 0, metres), built with ``ObjectRecipe.from_mesh_file(path,
            **mesh_args)`` (keywords: position, quat_wxyz, mass kg, friction, scale, hand).
        grasps_path: ``.npz`` or ``.json`` grasp file, see :func:`load_grasps`.
        config: trial settings.
        workers: worker processes (a SimModel target always runs in this process).
        progress: show a progress bar.
    """
    from ddg.hands import load_hand
    from ddg.sim._assembly import SimModel

    config = config or TrialConfig()
    if isinstance(target, str | Path):
        target = ObjectRecipe.from_mesh_file(target, **mesh_args)
    elif mesh_args:
        raise ConfigError(f"mesh keywords {sorted(mesh_args)} only apply to a mesh-file target")
    if isinstance(target, SimModel):
        hand = target.hand
        workers = 1
    elif isinstance(target, ObjectRecipe):
        hand = load_hand(target.hand)
    else:
        hand = resolve_target(target, config).hand
    waypoints, types = load_grasps(grasps_path, hand.waypoint_dim)
    jobs = [
        TrialJob(target, w, None if types is None else int(types[i]))
        for i, w in enumerate(waypoints)
    ]
    return simulate_many(jobs, workers=workers, progress=progress, config=config)
