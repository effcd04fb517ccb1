"""GM against each EM: every scorer's rank curves on one scene or a filtered set, an EM's ROC and
confusion matrix on the set's simulated grasps, and where to put two copies of a scene side by side.

Design choices:

- A scorer is anything that gives a scene's candidates scores, higher = better: the GM
  likelihood, an EM column stored in the index, an EM checkpoint (:class:`ddg.em.EMRanker`).
  ``"optimal"`` (:data:`OPTIMAL`) orders the successes first: the best any scorer can do.
- The filter picks the candidates: each scene's filtered grasps are ranked among themselves by
  every scorer (the GM by its likelihood, not by its stored ``gm_rank`` over all the scene's
  grasps), so every curve ranks the same candidates.
- Ties keep grasp-id order, the viewer's candidate order, so a one-scene set gives exactly the
  scene's curves.
- A checkpoint must score every grasp of a set (an image pass per view: seconds per scene on a
  CPU), so a set is bounded to ``max_scenes`` scenes picked by a hash of the scene id:
  deterministic, and stable when the filter narrows (a sampled scene stays sampled). Every
  scorer's set curves use the same sample, so they compare; :meth:`SetSample.describe` states
  it for the plot.
- ``success``: 1 success, 0 failure or collided (a table collision counts as a failed grasp,
  as in the paper's DS1 totals and :func:`ddg.eval.em_evaluation`), NaN unsimulated. Success at
  rank r averages the scenes whose rank-r grasp is known; precision@k counts an unknown grasp
  as no success (:func:`ddg.eval.precision_at_k`) and averages the scenes with at least k
  candidates.
"""

from __future__ import annotations

import dataclasses
import hashlib
import threading
import warnings
from collections import OrderedDict
from collections.abc import Callable, Mapping, Sequence

import numpy as np

from ddg.data._schema import EM_SCORE_COLUMNS
from ddg.errors import DdgError
from ddg.eval._em_quality import _groups, classification
from ddg.eval._ranking import order, precision_at_k

__all__ = [
    "OPTIMAL",
    "RankCurves",
    "SetSample",
    "SetScoreCache",
    "checkpoint_scene_scorer",
    "em_quality",
    "framing_distance",
    "rank_curves",
    "roc_curve",
    "sample_scenes",
    "score_set",
    "set_rank_curves",
    "side_by_side_offsets",
    "filtered_sample",
]

OPTIMAL = "optimal"
"""The curve of the order that puts every success first."""
SAMPLE_COLUMNS = (
    "grasp_id",
    "scene_id",
    "view_id",
    "grasp_type",
    "outcome",
    "likelihood",
    *EM_SCORE_COLUMNS,
)


@dataclasses.dataclass(frozen=True)
class RankCurves:
    """One scorer's curves over ranks 1..k_max (index 0 is rank 1).

    Attributes:
        success_at_rank: (k_max,) mean success of the grasp each scene ranks r-th.
        precision_at_k: (k_max,) mean fraction of successes among each scene's top k.
        scenes: how many scenes the means are over.
    """

    success_at_rank: np.ndarray
    precision_at_k: np.ndarray
    scenes: int


def _curves(success: np.ndarray, score: np.ndarray, groups: list[np.ndarray], k_max: int):
    at = np.full((len(groups), k_max), np.nan)
    prec = np.full((len(groups), k_max), np.nan)
    for i, sel in enumerate(groups):
        o = order(score[sel])
        y = success[sel][o][:k_max]
        at[i, : len(y)] = y
        prec[i] = precision_at_k(success[sel], o, k_max)
    with warnings.catch_warnings():  # an all-NaN column (past every scene's grasps) is NaN
        warnings.simplefilter("ignore", RuntimeWarning)
        return RankCurves(np.nanmean(at, axis=0), np.nanmean(prec, axis=0), len(groups))


def _check_scores(scores: Mapping[str, np.ndarray], n: int) -> dict[str, np.ndarray]:
    out = {}
    for name, v in scores.items():
        v = np.asarray(v, np.float64)
        if v.shape != (n,):
            raise DdgError(f"scorer {name!r} gave scores of shape {v.shape}; expected ({n},)")
        if name == OPTIMAL:
            raise DdgError(f"{OPTIMAL!r} is the successes-first order; name the scorer otherwise")
        out[name] = v
    return out


def rank_curves(
    success: np.ndarray, scores: Mapping[str, np.ndarray], k_max: int
) -> dict[str, RankCurves]:
    """One scene's curves for each scorer (name → (M,) scores) and :data:`OPTIMAL`.

    ``success`` is (M,) 1 / 0 / NaN (unsimulated), in the candidates' order.
    """
    y = np.asarray(success, np.float64).reshape(-1)
    groups = [np.arange(len(y))]
    out = {n: _curves(y, v, groups, k_max) for n, v in _check_scores(scores, len(y)).items()}
    out[OPTIMAL] = _curves(y, np.nan_to_num(y), groups, k_max)
    return out


@dataclasses.dataclass(frozen=True, eq=False)
class SetSample:
    """The grasps of the sampled scenes of a filtered set, sorted by scene id, then grasp id.

    Attributes:
        where: the filter as given (None: every grasp).
        n_scenes: scenes with at least one grasp matching the filter.
        scene_ids: the sampled scenes (at most ``max_scenes``), sorted.
        columns: name → (N,) array over the sample's grasps (:data:`SAMPLE_COLUMNS`; stored EM
            columns hold NaN where the index has none; ``outcome`` holds str or None).
    """

    where: str | None
    max_scenes: int
    n_scenes: int
    scene_ids: tuple[str, ...]
    columns: dict[str, np.ndarray]

    def __len__(self) -> int:
        return len(self.columns["grasp_id"])

    @property
    def success(self) -> np.ndarray:
        """(N,) 1 success, 0 failure or collided, NaN unsimulated."""
        return np.array(
            [np.nan if o is None else float(o == "success") for o in self.columns["outcome"]],
            np.float64,
        )

    @property
    def groups(self) -> list[np.ndarray]:
        """Per sampled scene (in ``scene_ids`` order), the indices of its grasps."""
        return _groups(self.columns["scene_id"])[1] if len(self) else []

    def describe(self) -> str:
        """What the set curves are over, for a plot's title."""
        part = "all" if len(self.scene_ids) == self.n_scenes else "a hash-sampled"
        return (
            f"{len(self.scene_ids)} of {self.n_scenes} scenes ({part}), {len(self):,} grasps"
            f"{'' if self.where is None else ' · ' + self.where}"
        )


def sample_scenes(scene_ids: Sequence[str], max_scenes: int) -> list[str]:
    """At most ``max_scenes`` of ``scene_ids``: the ones with the smallest BLAKE2 hash, sorted.

    The same scene is in or out whatever else is in the list, so a narrower filter keeps the
    scenes it still matches."""
    if int(max_scenes) < 1:
        raise DdgError(f"max_scenes must be at least 1; got {max_scenes}")
    ids = sorted(set(map(str, scene_ids)))
    if len(ids) <= max_scenes:
        return ids
    h = {s: hashlib.blake2b(s.encode(), digest_size=8).digest() for s in ids}
    return sorted(sorted(ids, key=h.__getitem__)[: int(max_scenes)])


def filtered_sample(ds, where: str | None, max_scenes: int) -> SetSample:
    """The sample of the grasps of ``ds`` (a :class:`ddg.data.Dataset`) matching ``where``.

    ``where`` is the user's SQL filter over the grasps index; it is validated here
    (:func:`ddg.data.where_sql`: a bad one is a ConfigError listing the columns).
    """
    from ddg.data import sql_literal, where_sql

    cond = where_sql(where, ds.query.columns("grasps"))
    t = ds.query.sql("grasps", lambda src: f"SELECT DISTINCT scene_id FROM {src} WHERE {cond}")
    all_ids = [] if t is None else [str(s) for s in t.column("scene_id").to_pylist()]
    ids = sample_scenes(all_ids, max_scenes) if all_ids else []
    cols: dict[str, np.ndarray] = {}
    if ids:
        within = ", ".join(sql_literal(s) for s in ids)
        tab = ds.query.select(
            "grasps",
            columns=list(SAMPLE_COLUMNS),
            order_by="scene_id, grasp_id",
            raw_where=f"({cond}) AND scene_id IN ({within})",
        ).to_pydict()
    else:
        tab = {c: [] for c in SAMPLE_COLUMNS}
    for c in SAMPLE_COLUMNS:
        v = tab[c]
        if c in ("scene_id", "outcome"):
            cols[c] = np.asarray(v, dtype=object).reshape(-1)
        elif c in ("grasp_id", "view_id", "grasp_type"):
            cols[c] = np.asarray(v, np.int64).reshape(-1)
        else:
            cols[c] = np.array([np.nan if x is None else x for x in v], np.float64).reshape(-1)
    return SetSample(where, int(max_scenes), len(all_ids), tuple(ids), cols)


SceneScorer = Callable[[str, np.ndarray, np.ndarray, np.ndarray], np.ndarray]
"""``(scene_id, grasp_ids, view_ids, grasp_types) -> (n,) scores`` of some of a scene's grasps."""


def checkpoint_scene_scorer(ds, ranker) -> SceneScorer:
    """A :data:`SceneScorer` for an EM checkpoint's ranker over the store ``ds``: each grasp
    scored on the view it was generated from, in that view's camera frame (the stored
    ``traj_cam``), from the view's stored DDG depth PNG (EM1-EM3) or cloud (EM-G), as the EM
    was trained and as ``ddg eval-em`` scores; one image pass per view."""
    from ddg.em._store_source import paired_rows, store_view_input

    def score(scene_id, grasp_ids, view_ids, grasp_types) -> np.ndarray:
        a = ds.scene_arrays(str(scene_id))
        g_rows, v_rows = paired_rows(a, grasp_ids, view_ids)
        out = np.full(len(g_rows), np.nan)
        for k in np.unique(v_rows):
            on = v_rows == k
            view = ranker.image_features(store_view_input(ranker, a, int(k)))
            out[on] = ranker.score(view, a["traj_cam"][g_rows[on]], np.asarray(grasp_types)[on])
        return out

    return score


def score_set(
    sample: SetSample,
    score_scene: SceneScorer,
    progress: Callable[[int, int], None] | None = None,
    cancel: threading.Event | None = None,
) -> np.ndarray | None:
    """(N,) scores of the sample's grasps, one ``score_scene`` call per sampled scene;
    ``progress(done, total)`` after each scene; None when ``cancel`` is set before the end."""
    c = sample.columns
    out = np.full(len(sample), np.nan)
    groups = sample.groups
    for i, sel in enumerate(groups):
        if cancel is not None and cancel.is_set():
            return None
        sid = str(c["scene_id"][sel[0]])
        v = np.asarray(
            score_scene(sid, c["grasp_id"][sel], c["view_id"][sel], c["grasp_type"][sel])
        )
        if v.shape != (len(sel),):
            raise DdgError(f"scene {sid}: scorer gave {v.shape} scores for {len(sel)} grasps")
        out[sel] = v
        if progress is not None:
            progress(i + 1, len(groups))
    return out


def set_rank_curves(
    sample: SetSample, scores: Mapping[str, np.ndarray], k_max: int
) -> dict[str, RankCurves]:
    """The set's curves for each scorer (name → (N,) scores of the sample) and :data:`OPTIMAL`:
    per scene, its filtered grasps ranked; then the mean over the sampled scenes."""
    y = sample.success
    groups = sample.groups
    out = {n: _curves(y, v, groups, k_max) for n, v in _check_scores(scores, len(y)).items()}
    out[OPTIMAL] = _curves(y, np.nan_to_num(y), groups, k_max)
    return out


def roc_curve(score: np.ndarray, success: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The ROC curve of ``score`` against ``success`` (bool): (fpr, tpr, thresholds), one point
    per distinct score from the highest down, starting at (0, 0) (threshold +inf) and ending at
    (1, 1); its trapezoid area is :func:`ddg.eval.roc_auc` (ties count half). NaN rates when a
    class is absent."""
    s = np.asarray(score, np.float64).reshape(-1)
    y = np.asarray(success, bool).reshape(-1)
    if s.shape != y.shape:
        raise DdgError(f"roc_curve: {s.shape} scores for {y.shape} labels")
    o = np.argsort(-s, kind="stable")
    s, y = s[o], y[o]
    last = np.r_[np.flatnonzero(np.diff(s) != 0), len(s) - 1] if len(s) else np.zeros(0, int)
    tp = np.cumsum(y)[last] if len(s) else np.zeros(0)
    fp = np.cumsum(~y)[last] if len(s) else np.zeros(0)
    n_pos, n_neg = int(y.sum()), int((~y).sum())
    with np.errstate(invalid="ignore", divide="ignore"):
        tpr = np.r_[0.0, tp] / (n_pos if n_pos else np.nan)
        fpr = np.r_[0.0, fp] / (n_neg if n_neg else np.nan)
    return fpr, tpr, np.r_[np.inf, s[last]]


def em_quality(score: np.ndarray, success: np.ndarray, threshold: float = 0.5) -> dict:
    """An EM's classification of simulated grasps: :func:`ddg.eval.classification` (TP, FP,
    TN, FN, accuracy, balanced accuracy, AUC, ...) at ``threshold`` plus its ROC curve
    (``fpr``, ``tpr``). Grasps with no score or no outcome (NaN) are left out; ``n`` counts the
    rest."""
    s = np.asarray(score, np.float64).reshape(-1)
    y = np.asarray(success, np.float64).reshape(-1)
    if s.shape != y.shape:
        raise DdgError(f"em_quality: {s.shape} scores for {y.shape} outcomes")
    ok = np.isfinite(s) & np.isfinite(y)
    out = classification(s[ok], y[ok] > 0.5, threshold)
    out["threshold"] = float(threshold)
    out["fpr"], out["tpr"], _ = roc_curve(s[ok], y[ok] > 0.5)
    return out


class SetScoreCache:
    """Filtered-set samples by (store, filter, max_scenes) and each scorer's scores of them by
    name, computed once and shared by the pages of a server (a checkpoint's pass over a set is
    the slow part). Thread-safe; the least recently used samples go beyond ``size``."""

    def __init__(self, size: int = 8) -> None:
        self.size = size
        self._lock = threading.Lock()
        self._items: OrderedDict[tuple, tuple[SetSample, dict[str, np.ndarray]]] = OrderedDict()

    @staticmethod
    def _key(ds, where, max_scenes) -> tuple:
        return (str(getattr(ds, "root", id(ds))), where, int(max_scenes))

    def sample(self, ds, where: str | None, max_scenes: int) -> SetSample:
        key = self._key(ds, where, max_scenes)
        with self._lock:
            if key in self._items:
                self._items.move_to_end(key)
                return self._items[key][0]
        s = filtered_sample(ds, where, max_scenes)
        with self._lock:
            self._items.setdefault(key, (s, {}))
            while len(self._items) > self.size:
                self._items.popitem(last=False)
            return self._items[key][0]

    def _scores_of(self, sample: SetSample) -> dict[str, np.ndarray] | None:
        for s, scores in self._items.values():
            if s is sample:
                return scores
        return None

    def get(self, sample: SetSample, name: str) -> np.ndarray | None:
        with self._lock:
            return (self._scores_of(sample) or {}).get(name)

    def put(self, sample: SetSample, name: str, scores: np.ndarray) -> None:
        with self._lock:
            held = self._scores_of(sample)
            if held is not None:
                held[name] = np.asarray(scores, np.float64)

    def known(self, sample: SetSample) -> dict[str, np.ndarray]:
        with self._lock:
            return dict(self._scores_of(sample) or {})


def side_by_side_offsets(
    points: np.ndarray, view_dir: np.ndarray, up=(0.0, 0.0, 1.0), gap: float = 0.15
) -> tuple[np.ndarray, np.ndarray, float]:
    """Where to move two copies of a scene so they stand side by side for a camera looking
    along ``view_dir``: (shift_left (3,), shift_right (3,), width) in metres, ``width`` being
    what the pair spans sideways. ``points`` (N, 3) is what one copy holds (cloud, hands); the
    copies move apart along the camera's right, ``gap`` × the copy's width between them."""
    p = np.asarray(points, np.float64).reshape(-1, 3)
    if not len(p):
        raise DdgError("side_by_side_offsets: no points to place")
    d = np.asarray(view_dir, np.float64)
    right = np.cross(d, np.asarray(up, np.float64))
    if np.linalg.norm(right) < 1e-9:  # looking straight down: any horizontal direction will do
        right = np.array([1.0, 0.0, 0.0])
    right /= np.linalg.norm(right)
    along = p @ right
    w = float(along.max() - along.min())
    w = max(w, 0.02)
    s = 0.5 * w * (1.0 + gap)
    return -s * right, s * right, 2 * s + w


def framing_distance(width: float, height: float, fov_y: float, aspect: float) -> float:
    """Camera distance at which a ``width`` × ``height`` (m) extent fills about 85 % of a view
    of vertical field of view ``fov_y`` (rad) and ``aspect`` (width / height)."""
    if not (0 < fov_y < np.pi) or aspect <= 0:
        raise DdgError(f"framing_distance: fov {fov_y} rad / aspect {aspect} is not a camera")
    t = np.tan(fov_y / 2)
    return float(max(height / 2 / t, width / 2 / (t * aspect)) / 0.85)
