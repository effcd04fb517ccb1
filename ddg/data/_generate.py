"""Data generation: scenes → single views → GM proposals → MuJoCo trials → the store.

Follows the paper's "Data Collection Methodology" step by step, per scene:
1. a new instance of an object of the split with its variations (``ddg.scene.sample_scene``);
2. the generating view I0 (view 0) → its object cloud, shifted by the calibration offset (step 3);
3. the GM proposes up to ``per_type`` grasps per grasp type (GM1: 10, step 4);
4. each grasp is tried in simulation, the table-collision precheck first (``collided``, step 5);
5. 19 further views, those with < 250 object points discarded; each grasp is paired with a view
   sampled with replacement from the remaining further views (step 6; I0 only when none
   survives) and stored in that view's camera frame as well as the world frame (step 7).
Scenes without a single success are counted and left out, as the paper's data sets.

Scenes are planned deterministically: scene k of a split is object ``k mod n`` of that split with
seed ``k div n`` (so ``--scenes N`` always names the same N scenes). Generation is resumable:
committed scenes are in the store, left-out scenes leave a marker in ``meta/left_out/``; a re-run
of the same command skips both, so a ``kill -9`` at any moment loses and duplicates nothing.

Scenes run in worker processes (or Ray tasks, ``ddg.data._ray``); the parent process is the only
writer. Three habits keep a long run safe:

- **A bounded window.** At most ``2 × workers`` scenes are submitted and not yet written; the next
  one is submitted when one is written. A finished scene (about 26 MB at the paper's settings,
  mostly its 20 float depth images) is dropped as soon as it is written, so the parent's memory
  stays flat however many scenes are planned (submitting them all at once kept every result
  alive in its future: 15.8 GB after 612 scenes).
- **Ctrl-C stops now.** Workers ignore SIGINT (a terminal sends it to the whole process group);
  the parent cancels what is queued, terminates the workers, closes the writer and raises
  :class:`GenerationInterrupted` with the summary so far. A scene caught mid-write is an
  uncommitted shard, which the next run removes and redoes.
- **Workers die with the parent.** Each worker polls its parent's pid (every ``PARENT_POLL_S``,
  from the moment it has imported ddg) and exits when the parent is gone (``kill -9``),
  instead of running on as an orphan that holds a CPU and never delivers its scene.
"""

from __future__ import annotations

import dataclasses
import itertools
import os
import signal
import threading
import time
from collections import Counter
from pathlib import Path

import numpy as np

from ddg._pool import stop_pool
from ddg.errors import ConfigError, SensingError, SimError, known

__all__ = [
    "GenerateConfig",
    "GenerationInterrupted",
    "SceneData",
    "SceneFailure",
    "generate",
    "generate_scene",
    "plan_scenes",
]

WINDOW_PER_WORKER = 2
"""Scenes in flight (submitted, not yet written) per worker: one running, one queued behind it
so a worker never waits for the parent's write."""

PARENT_POLL_S = 0.5
"""How often a worker checks that its parent is alive, s."""


@dataclasses.dataclass(frozen=True)
class GenerateConfig:
    """What ``ddg generate`` makes; defaults are the paper's."""

    split: str = "train"
    """Object split the scenes' objects come from: train, val or test."""
    scenes: int = 10
    """Scenes to attempt (scene ids 0 … n−1 of the split's plan)."""
    gm: str = "gm1"
    """Generative model: gm1 (the paper's DS1), or gm2 (its DS2: the grasps that hit the table
    are left out of the store, as the paper removed them from DS2)."""
    per_type: int | None = None
    """Grasps kept per grasp type (default: the paper's, GM1 10, GM2 50)."""
    n_views: int = 20
    """Views per scene: I0 plus 19 further ones (paper: 20)."""
    seed: int = 0
    """Seed of the proposal search and of the view pairing."""
    record: bool = True
    """Store each trial's recording for replay."""
    cloud_voxel: float = 0.003
    """Voxel edge for the stored clouds of the kept views, m (0: no clouds)."""
    hand: str = "dlr2"
    """Hand."""
    scene_ids: tuple[str, ...] = ()
    """Generate exactly these library scene ids (OBJECT-SEED) instead of the split's plan."""

    def __post_init__(self) -> None:
        from ddg.objects import SPLITS

        if self.split not in SPLITS:
            raise ConfigError(f"unknown split {self.split!r}; known: {known(SPLITS)}")
        if self.gm not in ("gm1", "gm2"):
            raise ConfigError(f"unknown generative model {self.gm!r}; known: gm1, gm2")
        if self.scenes < 1 or self.kept_per_type < 1 or self.n_views < 1:
            raise ConfigError("scenes, per_type and n_views must each be >= 1")
        if self.cloud_voxel < 0:
            raise ConfigError(f"cloud_voxel must be >= 0 m; got {self.cloud_voxel}")
        from ddg.scene import parse_scene_id

        for sid in self.scene_ids:
            parse_scene_id(sid)

    @property
    def kept_per_type(self) -> int:
        """``per_type``, or the paper's for the GM (GM1 10, GM2 50)."""
        return (10 if self.gm == "gm1" else 50) if self.per_type is None else self.per_type


@dataclasses.dataclass(eq=False)
class SceneData:
    """Everything one scene gives the store (the arguments of ``DatasetWriter.write_scene``)."""

    scene: object
    views: list
    depth: list
    grasps: list
    trajectories: np.ndarray
    recordings: list | None
    clouds: list | None
    removed_table: int = 0
    """Table-colliding grasps left out (GM2's DS2 rule)."""

    @property
    def n_success(self) -> int:
        return sum(g.outcome == "success" for g in self.grasps)


@dataclasses.dataclass(frozen=True)
class SceneFailure:
    """A scene whose task failed for good (on Ray: after its retries); reported, not written."""

    reason: str
    """What failed, e.g. ``NodeDiedError: ...`` or the scene code's exception."""


class GenerationInterrupted(KeyboardInterrupt):
    """Ctrl-C stopped :func:`generate`; ``summary`` counts what was committed before it.

    A ``KeyboardInterrupt``, so callers that catch that keep working; the workers are stopped and
    the writer closed by the time it is raised, and the same call resumes the set.
    """

    def __init__(self, summary: dict) -> None:
        super().__init__("generation interrupted")
        self.summary = summary


def plan_scenes(split: str, n: int) -> list[str]:
    """The first ``n`` scene ids of a split: object ``k mod n_objects`` with seed ``k div``."""
    from ddg.objects import library_specs

    ids = [s.object_id for s in library_specs() if s.split == split]
    return [f"{ids[k % len(ids)]}-{k // len(ids)}" for k in range(n)]


_GM_CACHE: dict[str, object] = {}


def _gm(config: GenerateConfig):
    key = f"{config.gm}/{config.hand}"
    if key not in _GM_CACHE:  # once per worker process
        from ddg.gm._pretrained import default_gm

        _GM_CACHE[key] = default_gm(config.gm, config.hand)
    return _GM_CACHE[key]


def generate_scene(scene_id: str, config: GenerateConfig, gm=None) -> SceneData:
    """Run the data-collection steps for one scene (deterministic for its id and the seed)."""
    from ddg.capture import capture_scene
    from ddg.data._records import GraspRecord
    from ddg.objects import make_object
    from ddg.scene import parse_scene_id, scene_from_id
    from ddg.sensing import voxel_downsample
    from ddg.sim import Cause, TrialConfig, simulate

    gm = gm or _gm(config)
    object_id, _ = parse_scene_id(scene_id)
    scene = scene_from_id(scene_id)
    cap = capture_scene(scene, make_object(object_id), n_views=config.n_views)
    views = list(cap.views)
    if not views or views[0].view_id != 0:
        return SceneData(scene, views, [], [], np.zeros((0, 10, 0)), None, None)
    i0 = views[0]
    rng = np.random.default_rng([config.seed, scene.seed])
    try:
        props = gm.propose(i0.cloud.points, i0.view.position, rng, per_type=config.kept_per_type)
    except SensingError:  # I0 too sparse for the GM: no proposals, the scene is left out
        return SceneData(scene, views, [], [], np.zeros((0, 10, 0)), None, None)
    order = props.best(len(props))
    further = [v.view_id for v in views[1:]] or [0]
    paired = rng.choice(further, size=len(order), replace=True)
    trial_cfg = TrialConfig(record=config.record)
    grasps, recordings, kept = [], [], []
    removed = 0
    for k, j in enumerate(order):
        r = simulate(scene, props.waypoints[j], trial_cfg, grasp_type=int(props.grasp_type[j]))
        if config.gm == "gm2" and r.cause == Cause.COLLIDED_TABLE:  # the paper's DS2 rule
            removed += 1
            continue
        rec = GraspRecord.from_trial(
            r, view_id=int(paired[k]), likelihood=float(props.likelihood[j]),
            gm_rank=len(grasps),  # the rank among the stored grasps
        )
        grasps.append(rec)
        recordings.append(r.recording if config.record else None)
        kept.append(j)
    clouds = None
    if config.cloud_voxel > 0:
        clouds = [
            v.cloud.points[voxel_downsample(v.cloud.points, config.cloud_voxel)] for v in views
        ]
    return SceneData(
        scene=scene,
        views=[v.view for v in views],
        depth=[v.frame.depth for v in views],
        grasps=grasps,
        trajectories=props.waypoints[np.asarray(kept, dtype=int)],
        recordings=recordings if config.record else None,
        clouds=clouds,
        removed_table=removed,
    )


def _left_out_dir(root: Path) -> Path:
    return Path(root) / "meta" / "left_out"


def _mark_left_out(root: Path, scene_id: str, why: str) -> None:
    d = _left_out_dir(root)
    d.mkdir(parents=True, exist_ok=True)
    tmp = d / f".{scene_id}.tmp"
    tmp.write_text(why + "\n")
    os.replace(tmp, d / scene_id)


def _worker(args):
    scene_id, config = args
    return scene_id, generate_scene(scene_id, config)


def _worker_init(parent_pid: int) -> None:
    """Run in each worker process before its first scene: leave SIGINT to the parent, and exit
    when the parent dies."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    watch = threading.Thread(target=_exit_with_parent, args=(parent_pid,), daemon=True)
    watch.start()


def _exit_with_parent(parent_pid: int) -> None:
    # A dead parent's children are re-parented (to init or a subreaper), so getppid() changes.
    # Polling, not prctl(PR_SET_PDEATHSIG): that fires when the *thread* that started the
    # worker exits, and it is Linux-only.
    while os.getppid() == parent_pid:
        time.sleep(PARENT_POLL_S)
    os._exit(1)


def generate(
    root: str | os.PathLike,
    config: GenerateConfig,
    workers: int = 1,
    ray_address: str | None = None,
    progress: bool = True,
    gm=None,
) -> dict:
    """Generate (or complete) the planned scenes of ``config`` into the store at ``root``.

    ``gm`` replaces the shipped GM (in this process only, so not with workers or Ray).
    Returns a summary: planned, already done, written, left out (no success), failed (scene id →
    reason; only Ray reports failures instead of raising, see ``ddg.data._ray``), grasps,
    outcomes, seconds. Ctrl-C raises :class:`GenerationInterrupted` once the workers are stopped
    and the store is closed.
    """
    if workers < 1:
        raise ConfigError(f"workers must be >= 1; got {workers}")
    if gm is not None and (workers > 1 or ray_address is not None):
        raise ConfigError("a custom gm runs in this process only: use workers=1 and no Ray")
    from ddg.data._writer import DatasetWriter

    root = Path(root)
    writer = DatasetWriter(root, hand=config.hand, generation=dataclasses.asdict(config))
    left_dir = _left_out_dir(root)
    planned = list(config.scene_ids) or plan_scenes(config.split, config.scenes)
    done = {s for s in planned if writer.has_scene(s) or (left_dir / s).exists()}
    todo = [s for s in planned if s not in done]
    summary = {"planned": len(planned), "already_done": len(done), "written": 0,
               "left_out": 0, "failed": {}, "grasps": 0, "outcomes": Counter()}  # fmt: skip
    bar = None
    if progress:
        from tqdm.auto import tqdm

        bar = tqdm(total=len(todo), unit="scene", desc=f"generate {config.split}")
    t0 = time.perf_counter()
    results = _results(todo, config, workers, ray_address, gm)
    interrupted = False
    try:
        for scene_id, data in results:
            if isinstance(data, SceneFailure):
                summary["failed"][scene_id] = data.reason
            else:
                _store(writer, root, config, scene_id, data, summary)
            del data  # stored: free it now, not when the next scene arrives
            if bar is not None:
                rate = summary["grasps"] / max(time.perf_counter() - t0, 1e-9)
                bar.set_postfix_str(f"{rate:.1f} grasps/s " + " ".join(
                    f"{k} {v}" for k, v in summary["outcomes"].most_common()))  # fmt: skip
                bar.update(1)
    except KeyboardInterrupt:
        interrupted = True
    finally:
        results.close()  # stops the workers (and cancels queued scenes) when not exhausted
        if bar is not None:
            bar.close()
        writer.close()
    summary["outcomes"] = dict(summary["outcomes"])
    summary["seconds"] = time.perf_counter() - t0
    if interrupted:
        raise GenerationInterrupted(summary)
    return summary


def _store(writer, root: Path, config: GenerateConfig, scene_id: str, data: SceneData,
           summary: dict) -> None:  # fmt: skip
    """Commit one finished scene, or mark it left out when it has no success."""
    if data.n_success == 0:
        _mark_left_out(root, scene_id, "no successful grasp" if data.grasps else "no proposals")
        summary["left_out"] += 1
    else:
        writer.write_scene(data.scene, data.views, data.depth, data.grasps, data.trajectories,
                           data.recordings, gm=config.gm.upper(), clouds=data.clouds)  # fmt: skip
        summary["written"] += 1
    summary["grasps"] += len(data.grasps)
    summary["outcomes"].update(g.cause or g.outcome for g in data.grasps)
    if data.removed_table:
        summary["removed_table"] = summary.get("removed_table", 0) + data.removed_table


def _results(todo, config, workers, ray_address, gm=None):
    """(scene_id, SceneData | SceneFailure) as they finish: here, in worker processes, or Ray."""
    if ray_address is not None:
        from ddg.data._ray import ray_results

        yield from ray_results(todo, config, ray_address)
    elif workers <= 1:
        for s in todo:
            yield s, generate_scene(s, config, gm)
    else:
        yield from _pool_results(todo, config, workers)


def _pool_results(todo, config, workers: int):
    """Run the scenes in ``workers`` spawned processes, at most ``WINDOW_PER_WORKER × workers``
    in flight, yielding each result once and keeping no reference to it afterwards.

    A scene's exception is re-raised here (a bug, not a flaky node: stop rather than burn the
    rest of the run); closing the generator early (Ctrl-C, an error in the caller) cancels the
    queued scenes and terminates the workers instead of waiting for them.
    """
    import multiprocessing as mp
    from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
    from concurrent.futures.process import BrokenProcessPool

    window = WINDOW_PER_WORKER * workers
    # Not a Pool: its daemonic workers may not start CoACD's guarded child process.
    ex = ProcessPoolExecutor(workers, mp_context=mp.get_context("spawn"),
                             initializer=_worker_init, initargs=(os.getpid(),))  # fmt: skip
    scenes = iter(todo)
    pending: set = set()
    finished = False
    try:
        while True:
            for s in itertools.islice(scenes, window - len(pending)):
                pending.add(ex.submit(_worker, (s, config)))
            if not pending:
                break
            done, pending = wait(pending, return_when=FIRST_COMPLETED)
            while done:
                yield done.pop().result()
        finished = True
    except BrokenProcessPool as e:
        # A worker ended without a word (the OS killed it: out of memory, kill -9). The
        # scenes committed so far are whole; the ones in flight were never written.
        raise SimError(
            f"a generate worker process died abruptly ({workers} workers; the OS may have "
            "killed it, e.g. for memory); the scenes written so far are kept: re-run the same "
            "command to resume (fewer --workers if memory ran out)"
        ) from e
    finally:
        if finished:
            ex.shutdown(wait=True)
        else:
            stop_pool(ex, pending)


