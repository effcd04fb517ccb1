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
Scenes run in worker processes (or Ray tasks); the parent process is the only writer.
"""

from __future__ import annotations

import dataclasses
import os
import time
from collections import Counter
from pathlib import Path

import numpy as np

from ddg.errors import ConfigError, SensingError, known

__all__ = ["GenerateConfig", "SceneData", "generate", "generate_scene", "plan_scenes"]


@dataclasses.dataclass(frozen=True)
class GenerateConfig:
    """What ``ddg generate`` makes; defaults are the paper's."""

    split: str = "train"
    """Object split the scenes' objects come from: train, val or test."""
    scenes: int = 10
    """Scenes to attempt (scene ids 0 … n−1 of the split's plan)."""
    gm: str = "gm1"
    """Generative model."""
    per_type: int = 10
    """Grasps kept per grasp type (paper: GM1 10, GM2 50)."""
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
        if self.gm != "gm1":
            raise ConfigError(f"unknown generative model {self.gm!r}; known: gm1")
        if self.scenes < 1 or self.per_type < 1 or self.n_views < 1:
            raise ConfigError("scenes, per_type and n_views must each be >= 1")
        if self.cloud_voxel < 0:
            raise ConfigError(f"cloud_voxel must be >= 0 m; got {self.cloud_voxel}")
        from ddg.scene import parse_scene_id

        for sid in self.scene_ids:
            parse_scene_id(sid)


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

    @property
    def n_success(self) -> int:
        return sum(g.outcome == "success" for g in self.grasps)


def plan_scenes(split: str, n: int) -> list[str]:
    """The first ``n`` scene ids of a split: object ``k mod n_objects`` with seed ``k div``."""
    from ddg.objects import library_specs

    ids = [s.object_id for s in library_specs() if s.split == split]
    return [f"{ids[k % len(ids)]}-{k // len(ids)}" for k in range(n)]


_GM_CACHE: dict[str, object] = {}


def _gm(config: GenerateConfig):
    if config.hand not in _GM_CACHE:  # once per worker process
        from ddg.gm._pretrained import default_gm1

        _GM_CACHE[config.hand] = default_gm1(config.hand)
    return _GM_CACHE[config.hand]


def generate_scene(scene_id: str, config: GenerateConfig, gm=None) -> SceneData:
    """Run the data-collection steps for one scene (deterministic for its id and the seed)."""
    from ddg.capture import capture_scene
    from ddg.data._records import GraspRecord
    from ddg.objects import make_object
    from ddg.scene import parse_scene_id, scene_from_id
    from ddg.sensing import voxel_downsample
    from ddg.sim import TrialConfig, simulate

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
        props = gm.propose(i0.cloud.points, i0.view.position, rng, per_type=config.per_type)
    except SensingError:  # I0 too sparse for the GM: no proposals, the scene is left out
        return SceneData(scene, views, [], [], np.zeros((0, 10, 0)), None, None)
    order = props.best(len(props))
    further = [v.view_id for v in views[1:]] or [0]
    paired = rng.choice(further, size=len(order), replace=True)
    trial_cfg = TrialConfig(record=config.record)
    grasps, recordings = [], []
    for k, j in enumerate(order):
        r = simulate(scene, props.waypoints[j], trial_cfg, grasp_type=int(props.grasp_type[j]))
        rec = GraspRecord.from_trial(
            r, view_id=int(paired[k]), likelihood=float(props.likelihood[j]), gm_rank=k
        )
        grasps.append(rec)
        recordings.append(r.recording if config.record else None)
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
        trajectories=props.waypoints[order],
        recordings=recordings if config.record else None,
        clouds=clouds,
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
    Returns a summary: planned, already done, written, left out (no success), grasps, outcomes.
    """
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
               "left_out": 0, "grasps": 0, "outcomes": Counter()}  # fmt: skip
    bar = None
    if progress:
        from tqdm.auto import tqdm

        bar = tqdm(total=len(todo), unit="scene", desc=f"generate {config.split}")
    t0 = time.perf_counter()
    try:
        for scene_id, data in _results(todo, config, workers, ray_address, gm):
            if data.n_success == 0:
                _mark_left_out(
                    root, scene_id, "no successful grasp" if data.grasps else "no proposals"
                )
                summary["left_out"] += 1
            else:
                writer.write_scene(data.scene, data.views, data.depth, data.grasps,
                                   data.trajectories, data.recordings, gm=config.gm.upper(),
                                   clouds=data.clouds)  # fmt: skip
                summary["written"] += 1
            summary["grasps"] += len(data.grasps)
            summary["outcomes"].update(g.cause or g.outcome for g in data.grasps)
            if bar is not None:
                rate = summary["grasps"] / max(time.perf_counter() - t0, 1e-9)
                bar.set_postfix_str(f"{rate:.1f} grasps/s " + " ".join(
                    f"{k} {v}" for k, v in summary["outcomes"].most_common()))  # fmt: skip
                bar.update(1)
    finally:
        if bar is not None:
            bar.close()
        writer.close()
    summary["outcomes"] = dict(summary["outcomes"])
    summary["seconds"] = time.perf_counter() - t0
    return summary


def _results(todo, config, workers, ray_address, gm=None):
    """(scene_id, SceneData) as they finish: in this process, a spawn pool, or Ray tasks."""
    if ray_address is not None:
        from ddg.data._ray import ray_results

        yield from ray_results(todo, config, ray_address)
    elif workers <= 1:
        for s in todo:
            yield s, generate_scene(s, config, gm)
    else:
        import multiprocessing as mp
        from concurrent.futures import ProcessPoolExecutor, as_completed

        # Not a Pool: its daemonic workers may not start CoACD's guarded child process.
        with ProcessPoolExecutor(workers, mp_context=mp.get_context("spawn")) as ex:
            futures = [ex.submit(_worker, (s, config)) for s in todo]
            for f in as_completed(futures):
                yield f.result()
