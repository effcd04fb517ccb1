"""How good are a GM's grasps in simulation? GM1 against a random-pose baseline on novel objects.

For each evaluation scene (test-split objects, never seen by the demonstrations) the generating
view I0 is captured, GM1 proposes up to ``per_type`` grasps per grasp type, and every proposal is
tried in the simulator. The baseline, measured in the same run on the same scenes and views, keeps
everything but the GM's choice of wrist pose: for each GM proposal it draws a random visible
cloud point, faces the palm towards it along the point's normal at a random roll, and uses the
same grasp model's configuration and approach (DESIGN.md "random wrist poses near the cloud with
each type's configuration"). Its "top" grasp is its first (it has no ranking).

Outcomes: ``collided`` counts as a failure (the paper's DS1 totals do the same). The paper's V1
analogue is GM1's top-ranked grasp; differences are tested with Fisher's exact test, as in the
paper's dominance diagram.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from ddg.errors import ConfigError, SensingError
from ddg.geometry import matrix_to_quat

__all__ = [
    "GMQualityConfig",
    "GMQualityReport",
    "evaluation_scene_ids",
    "fisher_p",
    "gm_quality",
    "random_baseline",
]


@dataclasses.dataclass(frozen=True)
class GMQualityConfig:
    """Settings of :func:`gm_quality`."""

    n_scenes: int = 50
    """Evaluation scenes (issue: at least 50)."""
    split: str = "test"
    """Object split the scenes are drawn from (the demonstrations use train objects)."""
    per_type: int = 10
    """GM1 grasps kept per grasp type (paper's GM1 data set: 10)."""
    seed: int = 0
    """Seed of the proposal search and of the baseline's poses."""
    workers: int = 2
    """Simulation worker processes."""
    palm_gap: tuple[float, float] = (0.0, 0.02)
    """Baseline: uniform gap between the palm face and the chosen point, metres."""

    def __post_init__(self) -> None:
        if self.n_scenes < 1:
            raise ConfigError(f"n_scenes must be >= 1; got {self.n_scenes}")
        if self.per_type < 1:
            raise ConfigError(f"per_type must be >= 1; got {self.per_type}")
        if not 0 <= self.palm_gap[0] <= self.palm_gap[1]:
            raise ConfigError(f"palm_gap must satisfy 0 <= lo <= hi m; got {self.palm_gap}")


@dataclasses.dataclass(frozen=True)
class GMQualityReport:
    """Per-scene rows and the summary of :func:`gm_quality`."""

    rows: list[dict]
    summary: dict

    def to_dict(self) -> dict:
        return {"summary": self.summary, "scenes": self.rows}


def evaluation_scene_ids(n: int, split: str = "test") -> list[str]:
    """``n`` deterministic scene ids cycling over the split's objects (seeds 0, 1, ...)."""
    from ddg.objects import library_specs

    ids = [s.object_id for s in library_specs() if s.split == split]
    if not ids:
        raise ConfigError(f"no objects in split {split!r}")
    return [f"{ids[i % len(ids)]}-{i // len(ids)}" for i in range(n)]


def random_baseline(gm, cloud_points, viewpoint, model_idx, rng, palm_gap=(0.0, 0.02)):
    """(M, W, 7+D) baseline trajectories: one random palm-facing pose per entry of ``model_idx``.

    The palm's centre is put ``palm_gap`` m off a random cloud point along its normal (oriented
    to the camera), the palm normal pointing at the point, rolled uniformly about it.
    """
    from ddg.sensing import estimate_features
    from ddg.sim import palm_extents

    hand = gm.hand
    f = estimate_features(cloud_points, viewpoint=viewpoint, query_voxel=0.003).compact()
    rng = np.random.default_rng(rng)
    m = len(model_idx)
    k = rng.integers(0, len(f), m)
    n = f.normals[k].astype(np.float64)
    # Wrist axes: x = palm normal (into the surface), z = fingers with a random roll about x.
    x = -n
    a = rng.standard_normal((m, 3))
    z = a - (a * x).sum(1, keepdims=True) * x
    z /= np.linalg.norm(z, axis=1, keepdims=True)
    y = np.cross(z, x)
    R = np.stack([x, y, z], axis=2) @ _hand_axes(hand)
    ext = palm_extents(hand)
    palm_centre = np.array(
        [ext["normal"][1], 0.5 * sum(ext["thumb"]), 0.5 * sum(ext["fingers"])]
    ) @ np.stack([hand.palm_normal, hand.thumb_direction, hand.finger_direction])
    gap = rng.uniform(*palm_gap, m)
    target = f.points[k].astype(np.float64) + n * gap[:, None]
    pos = target - np.einsum("mij,j->mi", R, palm_centre)
    joints = np.stack([gm.models[i].config.grasp for i in model_idx])
    grasps = np.concatenate([pos, matrix_to_quat(R), joints], axis=1)
    return gm.trajectories(grasps, np.asarray(model_idx))


def _hand_axes(hand) -> np.ndarray:
    """(3, 3) rows: the wrist frame's palm-normal, thumb and finger axes (in the wrist frame)."""
    return np.stack([hand.palm_normal, np.cross(hand.finger_direction, hand.palm_normal),
                     hand.finger_direction])  # fmt: skip


def gm_quality(config: GMQualityConfig | None = None, gm=None, progress: bool = True):
    """Run the evaluation; returns a :class:`GMQualityReport`."""
    from ddg.capture import capture_scene
    from ddg.gm._pretrained import default_gm1
    from ddg.objects import make_object
    from ddg.scene import parse_scene_id, scene_from_id
    from ddg.sim import TrialJob, simulate_many

    config = config or GMQualityConfig()
    gm = gm or default_gm1()
    jobs, spans, rows = [], [], []
    ids = evaluation_scene_ids(config.n_scenes, config.split)
    it = ids
    if progress:
        from tqdm.auto import tqdm

        it = tqdm(ids, desc="proposals", unit="scene")
    for i, sid in enumerate(it):
        scene = scene_from_id(sid)
        cap = capture_scene(scene, make_object(parse_scene_id(sid)[0]))
        if not cap.views:
            rows.append({"scene": sid, "skipped": "no view with 250 object points"})
            continue
        v = cap.views[0]
        try:
            props = gm.propose(v.cloud.points, v.view.position, [config.seed, i], config.per_type)
        except SensingError as e:  # too sparse a view for GM1: the scene has no proposals
            rows.append({"scene": sid, "skipped": str(e)})
            continue
        order = props.best(len(props))
        base = random_baseline(gm, v.cloud.points, v.view.position, props.model_index[order],
                               [config.seed, i, 1], config.palm_gap)  # fmt: skip
        start = len(jobs)
        jobs += [TrialJob(scene, props.waypoints[j], int(props.grasp_type[j])) for j in order]
        jobs += [TrialJob(scene, w) for w in base]
        spans.append((sid, v.view_id, start, len(order)))
    results = simulate_many(jobs, workers=config.workers, progress=progress)
    ok = np.array([r.outcome == "success" for r in results])
    gm_top, gm_all, b_top, b_all = [], [], [], []
    for sid, view_id, start, m in spans:
        g = ok[start : start + m]
        b = ok[start + m : start + 2 * m]
        rows.append({"scene": sid, "view": view_id, "grasps": m, "gm_top": bool(g[0]),
                     "gm_success": int(g.sum()), "baseline_top": bool(b[0]),
                     "baseline_success": int(b.sum())})  # fmt: skip
        gm_top.append(g[0])
        b_top.append(b[0])
        gm_all.append(g)
        b_all.append(b)
    gm_all, b_all = np.concatenate(gm_all), np.concatenate(b_all)

    def rate(x):
        return {"successes": int(np.sum(x)), "trials": len(x), "rate": float(np.mean(x))}

    def p_value(a, b):
        return fisher_p(int(np.sum(a)), len(a), int(np.sum(b)), len(b))

    summary = {
        "scenes": len(spans),
        "skipped": [r for r in rows if "skipped" in r],
        "gm_top": rate(gm_top),
        "baseline_top": rate(b_top),
        "top_p_value": p_value(gm_top, b_top),
        "gm_all": rate(gm_all),
        "baseline_all": rate(b_all),
        "all_p_value": p_value(gm_all, b_all),
        "causes_gm": _causes(results, spans, gm=True),
        "causes_baseline": _causes(results, spans, gm=False),
    }
    return GMQualityReport(rows, summary)


def fisher_p(a_success: int, a_n: int, b_success: int, b_n: int) -> float:
    """Two-sided Fisher exact p-value of a_success of a_n against b_success of b_n."""
    from scipy.stats import fisher_exact

    table = [[a_success, a_n - a_success], [b_success, b_n - b_success]]
    return float(fisher_exact(table, alternative="two-sided").pvalue)


def _causes(results, spans, gm: bool) -> dict[str, int]:
    from collections import Counter

    c = Counter()
    for _, _, start, m in spans:
        lo = start if gm else start + m
        c.update((r.cause or r.outcome) for r in results[lo : lo + m])
    return dict(c)
