"""Variants of the paper's evaluation: what each one reads of a test case and how it picks.

A variant scores GM1's candidates on one case view (``score``) and, for the tuning variants
V12-V17, refines the top one (``refine``). EM variants take any checkpoint: the ranker's
``view_input`` says whether it reads the EM image (EM1-EM3) or the cloud (EM-G).
"""

from __future__ import annotations

import dataclasses
import hashlib
from collections.abc import Callable
from pathlib import Path

import numpy as np

from ddg.errors import ConfigError, known

__all__ = [
    "TUNE_NAMES",
    "VIEW_INPUTS",
    "CaseView",
    "ENSEMBLE_COMBINE",
    "EMScorer",
    "MeanScorer",
    "RefinedGrasp",
    "Variant",
    "case_cloud_input",
    "case_em_image",
    "em_variant",
    "ensemble_probability",
    "ensemble_variant",
    "gm_variant",
    "on_gm",
    "tune_variant",
]

#: The paper's variant number of each tuning method (Table "evaluated combinations").
TUNE_NAMES = {"ga1": "V12", "ga2": "V13", "ga3": "V14", "sa1": "V15", "sa2": "V16", "sa3": "V17"}


@dataclasses.dataclass(frozen=True, eq=False)
class CaseView:
    """What a variant may look at: the single view of one test case."""

    case_id: str
    """e.g. "mug_021-0/v7": scene id / view id."""
    em_image: np.ndarray
    """(224, 224, 3) float32 EM image of the view (from its DDG depth PNG, as EMs are trained)."""
    cloud_world: np.ndarray
    """(P, 3) float32 segmented object cloud, world frame (m)."""
    T_world_cam: np.ndarray
    """(4, 4) camera (OpenCV) → world."""
    intrinsics: object
    """The view's ``ddg.sensing.Intrinsics``."""
    view_position: np.ndarray
    """(3,) camera centre, world (m)."""


@dataclasses.dataclass(frozen=True)
class RefinedGrasp:
    """A grasp a tuning variant made from a candidate (simulated instead of the candidate)."""

    waypoints: np.ndarray
    """(W, 7+D) world-frame waypoints (m, wxyz, rad)."""
    grasp_type: int
    score: float
    """The objective's success probability of the tuned grasp."""
    start_score: float = float("nan")
    """Its success probability before tuning."""


@dataclasses.dataclass(frozen=True, eq=False)
class Variant:
    """One way of choosing the grasp to execute from GM1's candidates (the paper's V1-V17)."""

    name: str
    """"V1", "V4", ..."""
    label: str
    """"GM1", "GM1+EM1 (em1_lite)", ..."""
    score: Callable[[CaseView, object], np.ndarray]
    """(case view, GM proposals best-first) → (M,) scores, higher = better; the top one is picked
    (ties in GM order)."""
    is_em: bool = True
    """The scores are success probabilities (TP/FP/accuracy at 0.5 are reported)."""
    refine: Callable[[CaseView, object, int, np.random.Generator], RefinedGrasp] | None = None
    """Tuning variants: (case, proposals, index of the top candidate, rng) → the grasp to try."""
    identity: dict = dataclasses.field(default_factory=dict)
    """What else identifies the variant in ``DIR/config.json`` (checkpoint hash, method)."""
    gm: str | None = None
    """A variant with a generative model of its own ("gm2": the paper's V2) proposes on the same
    case view and ``score`` ranks those proposals instead of GM1's (``gm_per_type`` per grasp
    type); its scores are not GM1's candidates', so it has no EM metrics."""
    gm_per_type: int = 50


def case_em_image(case: CaseView) -> np.ndarray:
    """The default view input of an EM: the case's EM image."""
    return case.em_image


def case_cloud_input(case: CaseView):
    """EM-G's view input: the case's object cloud and camera (``ddg.em.EMGInput``)."""
    from ddg.em import EMGInput

    return EMGInput(case.cloud_world, case.T_world_cam, case.intrinsics)


VIEW_INPUTS = {"image": case_em_image, "cloud": case_cloud_input}
"""A ranker's ``view_input`` kind → how a case view becomes its input."""


def _likelihood(case: CaseView, props) -> np.ndarray:
    return np.asarray(props.likelihood, np.float64)


def gm_variant(name: str = "V1", label: str = "GM1", gm: str | None = None,
               per_type: int = 50) -> Variant:  # fmt: skip
    """A GM alone: the candidate of highest likelihood. ``gm=None``: GM1's candidates (the
    paper's V1); ``gm="gm2"``: GM2's own proposals on the same view, ``per_type`` per grasp
    type (the paper's V2 and its DS2: 50)."""
    if gm is None:
        return Variant(name, label, _likelihood, is_em=False, identity={"score": "gm1 likelihood"})
    return Variant(
        name,
        label,
        _likelihood,
        is_em=False,
        gm=gm,
        gm_per_type=per_type,
        identity={"score": f"{gm} likelihood", "gm": gm, "per_type": per_type},
    )


def load_em_ranker(path: Path, hand: str):
    """The ranker of a checkpoint (verified against ``hand``): ``EMRanker`` for EM1-EM3,
    ``EMGRanker`` for EM-G (``ddg.em.make_ranker``)."""
    from ddg.em import load_checkpoint, make_ranker

    model, config, _ = load_checkpoint(path, hand=hand)
    return make_ranker(model, config)


class EMScorer:
    """A variant's ``score``: an EM ranker's success probabilities of every candidate, on the
    case's view in its camera frame. Picklable (the ranker is reloaded in each worker process).

    Args:
        path: the checkpoint; hand: its hand name.
        view_input: case → what the ranker reads as a view (default: the EM image).
        loader: (path, hand) → a ranker with ``score(view, waypoints_cam, types)`` and
            ``objective(view)`` (default :func:`load_em_ranker`).
    """

    def __init__(self, path, hand: str = "dlr2", view_input=None, loader=None) -> None:
        self.path = Path(path)
        self.hand = hand
        self.view_input = view_input or case_em_image
        self.loader = loader or load_em_ranker
        self._ranker = None

    @property
    def ranker(self):
        if self._ranker is None:
            self._ranker = self.loader(self.path, self.hand)
        return self._ranker

    def __call__(self, case: CaseView, props) -> np.ndarray:
        from ddg.em import to_camera_frame

        w_cam = to_camera_frame(props.waypoints, case.T_world_cam)
        return np.asarray(
            self.ranker.score(self.view_input(case), w_cam, props.grasp_type), np.float64
        )

    def __getstate__(self) -> dict:
        return {**self.__dict__, "_ranker": None}  # models travel as their path, not pickled


def _file_sha256(path: Path) -> str | None:
    if not path.is_file():
        return None
    return hashlib.sha256(path.read_bytes()).hexdigest()


def em_variant(
    name: str, path, hand: str = "dlr2", view_input=None, label: str | None = None, loader=None
) -> Variant:
    """A GM1 + EM variant (V3-V5 with EM1-EM3): the candidate of highest EM success probability.

    The checkpoint is loaded now, so a bad path or hand fails before any case runs.
    ``view_input`` (case → the ranker's view) and ``loader`` are the hooks for evaluators that
    read another view input than the EM image (EM-G reads the cloud).
    """
    scorer = EMScorer(path, hand, view_input, loader)
    reads = getattr(scorer.ranker, "view_input", "image")
    if view_input is None and reads in VIEW_INPUTS:
        scorer.view_input = VIEW_INPUTS[reads]
    elif view_input is None:
        raise ConfigError(
            f"{path}: its ranker reads a view as {reads!r}; known: {known(VIEW_INPUTS)}; give "
            "em_variant a view_input (case view → the ranker's input)"
        )
    arch = str(getattr(scorer.ranker.config, "arch", "em")).upper()
    label = label or f"GM1+{arch} ({scorer.path.stem})"
    view_input = getattr(scorer.view_input, "__qualname__", repr(scorer.view_input))
    identity = {"checkpoint": scorer.path.name, "sha256": _file_sha256(scorer.path),
                "view_input": view_input}  # fmt: skip
    return Variant(name, label, scorer, is_em=True, identity=identity)


#: How an ensemble variant joins its members' success probabilities p_i (see MeanScorer).
ENSEMBLE_COMBINE = ("prob", "logit")


class MeanScorer:
    """An ensemble variant's ``score``: one success probability per candidate from several EM
    scorers, each on its own view input (EM1's image, EM-G's cloud).

    ``combine="prob"``: the mean of the members' probabilities. ``"logit"``: the sigmoid of the
    mean of their logits (probabilities clipped to [1e-6, 1 - 1e-6]), so a member that is sure
    weighs more. Both are a choice beyond the paper (it ranks with one EM); which one, if any,
    to use is a choice to make on validation cases (``ddg eval-gea --split val``).
    """

    def __init__(self, scorers: list[EMScorer], combine: str = "prob") -> None:
        if len(scorers) < 2:
            raise ConfigError(f"an ensemble needs at least two EMs; got {len(scorers)}")
        self.scorers, self.combine = list(scorers), _checked_combine(combine)

    def __call__(self, case: CaseView, props) -> np.ndarray:
        return ensemble_probability([s(case, props) for s in self.scorers], self.combine)


def ensemble_probability(probabilities, combine: str = "logit") -> np.ndarray:
    """(M,) joint success probability of K members' (K, M) probabilities: their mean
    (``"prob"``) or the sigmoid of their mean logit (``"logit"``, clipped to [1e-6, 1 - 1e-6])."""
    p = np.asarray(probabilities, np.float64)
    if _checked_combine(combine) == "prob":
        return p.mean(axis=0)
    p = np.clip(p, 1e-6, 1.0 - 1e-6)
    z = (np.log(p) - np.log1p(-p)).mean(axis=0)
    return 1.0 / (1.0 + np.exp(-z))


def _checked_combine(combine: str) -> str:
    if combine not in ENSEMBLE_COMBINE:
        raise ConfigError(f"unknown ensemble combine {combine!r}; known: {known(ENSEMBLE_COMBINE)}")
    return combine


def ensemble_variant(
    name: str, paths, hand: str = "dlr2", combine: str = "prob", label: str | None = None
) -> Variant:
    """GM1 + an ensemble of EMs: the candidate of highest joint success probability
    (:class:`MeanScorer`). Each checkpoint is loaded now, as in :func:`em_variant`. Tuning
    variants cannot climb an ensemble (``tune_variant`` refuses it)."""
    members = [em_variant(f"{name}[{i}]", p, hand=hand) for i, p in enumerate(paths)]
    scorer = MeanScorer([m.score for m in members], combine)
    label = label or "GM1+" + " & ".join(m.label.removeprefix("GM1+") for m in members) + (
        f" ({combine} mean)")  # fmt: skip
    identity = {"ensemble": [m.identity for m in members], "combine": combine}
    return Variant(name, label, scorer, is_em=True, identity=identity)


class _Tuner:
    """A tuning variant's ``refine``: ``ddg.opt.tune_top`` from the EM's top candidate."""

    def __init__(self, method: str, scorer: EMScorer, ga=None, sa=None) -> None:
        self.method, self.scorer, self.ga, self.sa = method, scorer, ga, sa
        self._hand = None

    def __call__(self, case: CaseView, props, top: int, rng) -> RefinedGrasp:
        from ddg.em import to_camera_frame, to_world_frame
        from ddg.hands import load_hand
        from ddg.opt import tune_top

        if self._hand is None:
            self._hand = load_hand(self.scorer.hand)
        w_cam = to_camera_frame(props.waypoints[top : top + 1], case.T_world_cam)
        r = tune_top(self.method, self.scorer.ranker, self.scorer.view_input(case), w_cam,
                     props.grasp_type[top : top + 1], self._hand, T_world_cam=case.T_world_cam,
                     ga=self.ga, sa=self.sa, rng=rng)  # fmt: skip
        return RefinedGrasp(to_world_frame(r.waypoints, case.T_world_cam), int(r.grasp_type),
                            float(r.score), r.start_score)  # fmt: skip

    def __getstate__(self) -> dict:
        return {**self.__dict__, "_hand": None}


def on_gm(variant: Variant, name: str, gm: str = "gm2", per_type: int = 50) -> Variant:
    """``variant``'s scorer ranking the proposals of another GM on the same case view (the
    paper's V9-V11: an EM ranking GM2's proposals), named ``name``."""
    if variant.refine is not None or variant.gm is not None:
        raise ConfigError(f"variant {variant.name} cannot rank another GM's proposals")
    return dataclasses.replace(
        variant, name=name, label=variant.label.replace("GM1", gm.upper(), 1), gm=gm,
        gm_per_type=per_type, identity={**variant.identity, "gm": gm, "per_type": per_type},
    )  # fmt: skip


def tune_variant(method: str, em: Variant, name: str | None = None, ga=None, sa=None) -> Variant:
    """GA1-3 / SA1-3 tuning of ``em``'s top candidate against its EM (the paper's V12-V17).

    Args:
        method: "ga1" … "sa3" (any case); name defaults to the paper's V12 … V17.
        em: a variant made by :func:`em_variant`.
        ga, sa: ``ddg.opt.GAConfig`` / ``SAConfig`` (default: the paper's settings).
    """
    m = method.lower()
    if m not in TUNE_NAMES:
        raise ConfigError(f"unknown tuning method {method!r}; known: {known(TUNE_NAMES)}")
    if not isinstance(em.score, EMScorer) or em.gm is not None:
        raise ConfigError(
            f"variant {em.name} ({em.label}) is not an EM variant of GM1's candidates; tuning "
            "needs one"
        )
    cfg = ga if m.startswith("ga") else sa
    identity = {"method": m, "em": em.name, **em.identity,
                "settings": dataclasses.asdict(cfg) if cfg is not None else "paper"}  # fmt: skip
    return Variant(name or TUNE_NAMES[m], f"{em.label} + {m.upper()}", em.score, is_em=False,
                   refine=_Tuner(m, em.score, ga, sa), identity=identity)  # fmt: skip
