"""The paper's evaluation in simulation: which variant's top grasp succeeds, case by case.

Paper, section "Simulation Analysis" (Table "Simulation results for all variants tested", the
dominance diagram, the success-vs-rank figure). A **test case** is one test-split library scene
and one of its kept views, drawn with the seed. GM1 proposes from that view's cloud (``per_type``
per grasp type, about 100 candidates), every **variant** picks its top grasp from the same
candidates, and only the picks are simulated (identical picks once), so every variant is tried
on the same cases and the comparison is paired. The first ``full_cases`` cases simulate every
candidate: their labels give the EM's confusion counts and the success-vs-rank curves.

Readings of the paper:

- The paper's test set *replaces* the GM ("the test set effectively replaces the GM as it
  contains, for any scene, a complete list of grasps"); here GM1 proposes live on the case's
  view, and that view is also the EM's input, in its camera frame, so the GM and the EM see the
  same single view.
- The EM image is computed from the view's DDG depth PNG (``em_image_from_ddg`` of
  ``ddg_depth_png``), the form the EMs are trained on (``ddg.em.store_source``), not from the
  float depth (``em_image``), whose curvature channels differ.
- V12-V17 tune the top candidate of one EM variant (the paper tunes against V8's EM3) with
  GA1-3 / SA1-3 (``ddg.opt.tune_top``); their tuned grasp is simulated.
- A table collision counts as a failure (the paper's DS1 totals do the same).
- The paper's test sets hold only scenes with a successful grasp (section "Data Collection
  Methodology": "DS1 and DS2 only contain scenes that have at least one successful grasp"; TS1
  is DS1's test part, TS2 DS2's). Here every case counts; with ``paper_cases`` each variant's
  candidates are also simulated in their GM's order until one succeeds (or none is left), and
  the report adds the rates on the cases where one did, each variant on its own candidates'
  cases (V1 and the EMs of GM1's on TS1-like cases, V2 on TS2-like ones), as the paper does.

Resumable: ``DIR/config.json`` states what was evaluated; ``DIR/cases.jsonl`` gets one JSON line
per finished case (or skipped scene), written by this process only.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import os
import pickle
import time
from collections.abc import Sequence
from concurrent.futures import FIRST_COMPLETED, Future, wait
from pathlib import Path

import numpy as np

from ddg._pool import stop_pool
from ddg.errors import ConfigError, DatasetError, SensingError
from ddg.eval._gea_variants import (
    TUNE_NAMES,
    CaseView,
    EMScorer,
    MeanScorer,
    RefinedGrasp,
    Variant,
    case_em_image,
    em_variant,
    ensemble_probability,
    ensemble_variant,
    gm_variant,
    on_gm,
    tune_variant,
)

__all__ = [
    "CONFIG_VERSION",
    "TUNE_NAMES",
    "CaseView",
    "EMScorer",
    "MeanScorer",
    "GEAConfig",
    "GEAReport",
    "RefinedGrasp",
    "Variant",
    "case_em_image",
    "em_variant",
    "ensemble_probability",
    "ensemble_variant",
    "gea_evaluation",
    "gm_variant",
    "on_gm",
    "tune_variant",
]

CONFIG_VERSION = 2
NO_PROPOSAL = "no_proposal"
"""The cause of a variant's failure when its own GM proposed nothing on the case's view."""


@dataclasses.dataclass(frozen=True)
class GEAConfig:
    """Settings of :func:`gea_evaluation`."""

    n_cases: int = 300
    """Test cases (a scene and one kept view each); may grow on a re-run (the paper: 1539)."""
    full_cases: int = 20
    """The first K cases simulate every candidate (labels for EM metrics and the curves)."""
    split: str = "test"
    """Object split: "test" (report this) or "val" (choices are made on val; report test)."""
    seed: int = 0
    """Seed of the view choice, GM1's search and SA's perturbations."""
    per_type: int = 10
    """GM1 candidates kept per grasp type (the paper's GM1 data set: 10, about 100 per case)."""
    hand: str = "dlr2"
    """Hand of GM1 and the EMs."""
    workers: int = 1
    """Worker processes, one case each at a time (results are written by this process)."""
    max_scenes: int | None = None
    """Scenes tried before giving up on n_cases usable ones (default 2·n_cases + 50)."""
    paper_cases: bool = False
    """Also find whether any of each variant's candidates succeeds (simulated in GM order until
    one does), for the paper's test cases: the scenes with a successful grasp (module doc)."""

    def __post_init__(self) -> None:
        if self.n_cases < 1:
            raise ConfigError(f"n_cases must be >= 1; got {self.n_cases}")
        if self.full_cases < 0 or self.per_type < 1 or self.workers < 1:
            raise ConfigError(
                f"full_cases {self.full_cases} must be >= 0, per_type {self.per_type} and "
                f"workers {self.workers} >= 1"
            )
        if self.split not in ("test", "val"):
            raise ConfigError(
                f"split must be test or val (never the objects GM1 and the EMs learned from); "
                f"got {self.split!r}"
            )


@dataclasses.dataclass(frozen=True)
class GEAReport:
    """The case records and the summary of :func:`gea_evaluation`; ``files`` are in ``out``."""

    summary: dict
    records: list[dict]
    files: dict[str, str]

    def to_dict(self) -> dict:
        return {**self.summary, "files": self.files}


# ---------------------------------------------------------------- per case (worker side)

_CTX: dict = {}


def _init_worker(variants, config, gm) -> None:
    import signal

    signal.signal(signal.SIGINT, signal.SIG_IGN)  # the parent handles Ctrl-C and stops us
    try:
        import torch

        torch.set_num_threads(1)  # K workers on K cores: no oversubscription
    except ImportError:  # pragma: no cover - torch is a dependency
        pass
    _CTX.update(variants=variants, config=config, gm=gm)


def _gm(ctx: dict):
    if ctx.get("gm") is None:
        from ddg.gm._pretrained import default_gm1

        ctx["gm"] = default_gm1(ctx["config"].hand)
    return ctx["gm"]


def _own_gm(ctx: dict, name: str):
    """A variant's own generative model (V2: GM2), learned or loaded once per process."""
    gms = ctx.setdefault("own_gms", {})
    if name not in gms:
        from ddg.gm._pretrained import default_gm

        gms[name] = default_gm(name, ctx["config"].hand)
    return gms[name]


def _hash(waypoints: np.ndarray, grasp_type: int) -> str:
    h = hashlib.sha1(np.ascontiguousarray(waypoints, np.float64).tobytes())
    h.update(str(int(grasp_type)).encode())
    return h.hexdigest()[:16]


def _simulate(scene_id: str, grasps: list[tuple[np.ndarray, int]]) -> list[tuple[str, str | None]]:
    from ddg.scene import scene_from_id
    from ddg.sim import simulate

    scene = scene_from_id(scene_id)
    out = []
    for w, t in grasps:
        r = simulate(scene, w, grasp_type=int(t))
        out.append((r.outcome, r.cause))
    return out


def _any_success(scene_id: str, props, sims: dict) -> bool:
    """Whether any of ``props``' candidates succeeds: those in ``sims`` are read, the rest are
    simulated in GM order until one succeeds (each added to ``sims``)."""
    for w, t in zip(props.waypoints, props.grasp_type, strict=True):
        h = _hash(w, t)
        if h not in sims:
            sims[h] = _simulate(scene_id, [(w, int(t))])[0]
        if sims[h][0] == "success":
            return True
    return False


def case_view(views: Sequence, seed: int, scene_seed: int):
    """The kept view a case of this scene uses: one drawn with (seed, the scene's seed)."""
    return views[int(np.random.default_rng([seed, scene_seed]).integers(len(views)))]


def _prepare(pos: int, scene_id: str, ctx: dict | None = None) -> dict:
    """Capture, propose, let every variant pick, simulate the picks (one trial per distinct
    grasp). A skipped scene returns ``{"pos", "scene", "skipped"}``."""
    from ddg.capture import capture_scene
    from ddg.eval._ranking import order
    from ddg.objects import make_object
    from ddg.scene import parse_scene_id, scene_from_id
    from ddg.sensing import ddg_depth_png, em_image_from_ddg

    ctx = _CTX if ctx is None else ctx
    cfg, variants = ctx["config"], ctx["variants"]
    t0 = time.perf_counter()
    scene = scene_from_id(scene_id)
    cap = capture_scene(scene, make_object(parse_scene_id(scene_id)[0]))
    if not cap.views:
        return {"pos": pos, "scene": scene_id, "skipped": "no kept view (>= 250 object points)"}
    v = case_view(cap.views, cfg.seed, scene.seed)
    try:
        props = _gm(ctx).propose(v.cloud.points, v.view.position, [cfg.seed, scene.seed, 1],
                                 cfg.per_type)  # fmt: skip
    except SensingError as e:  # too sparse a view for GM1: the next scene is taken instead
        return {"pos": pos, "scene": scene_id, "skipped": f"view {v.view_id}: {e}"}
    props = props.top(len(props))  # index i = GM rank i, so ties in any score keep GM order
    case = CaseView(f"{scene_id}/v{v.view_id}",
                    em_image_from_ddg(ddg_depth_png(v.frame), v.view.intrinsics),
                    np.asarray(v.cloud.points, np.float32), np.asarray(v.view.T_world_cam),
                    v.view.intrinsics, v.view.position)  # fmt: skip
    m = len(props)
    scores, picks, grasps, own_keys = {}, {}, {}, {}
    proposed: dict[tuple[str, int], object] = {}  # (GM, per type) → its proposals, or why not
    for k, var in enumerate(variants):
        if var.gm is not None:  # its own proposals on the same view, e.g. V2 (GM2)
            key = (var.gm, var.gm_per_type)
            if key not in proposed:
                # One proposal per GM and case, shared by its variants (V2 and V9-V11 rank the
                # same GM2 grasps, as the paper's TS2); the seed's last word, 1, is V2's old
                # place in the variant list, so runs made before this re-create.
                try:
                    own = _own_gm(ctx, var.gm).propose(
                        v.cloud.points, v.view.position, [cfg.seed, scene.seed, 3, 1], key[1]
                    )
                    proposed[key] = own.top(len(own))
                except SensingError as e:  # the case stays: these variants have no grasp
                    proposed[key] = e
            own = proposed[key]
            if isinstance(own, SensingError):
                picks[var.name] = {"index": None, "gm": var.gm, "hash": None, "score": None,
                                   "n_candidates": 0, "why": str(own)}  # fmt: skip
                continue
            own_keys[var.name] = key
            s = np.asarray(var.score(case, own), np.float64).reshape(-1)
            top = int(order(s)[0])
            h = _hash(own.waypoints[top], own.grasp_type[top])
            grasps[h] = (own.waypoints[top], int(own.grasp_type[top]))
            picks[var.name] = {"index": None, "gm": var.gm, "hash": h, "score": float(s[top]),
                               "n_candidates": len(own)}  # fmt: skip
            continue
        s = np.asarray(var.score(case, props), np.float64).reshape(-1)
        if len(s) != m:
            raise ConfigError(f"variant {var.name} scored {len(s)} of {m} candidates")
        top = int(order(s)[0])
        if var.refine is None:
            scores[var.name] = s.tolist()
            h = _hash(props.waypoints[top], props.grasp_type[top])
            grasps[h] = (props.waypoints[top], int(props.grasp_type[top]))
            picks[var.name] = {"index": top, "hash": h, "score": float(s[top])}
        else:
            g = var.refine(case, props, top, np.random.default_rng([cfg.seed, scene.seed, 2, k]))
            h = _hash(g.waypoints, g.grasp_type)
            grasps[h] = (np.asarray(g.waypoints, np.float64), int(g.grasp_type))
            picks[var.name] = {"index": None, "start": top, "hash": h, "score": float(g.score),
                               "start_score": float(g.start_score)}  # fmt: skip
    sims = dict(zip(grasps, _simulate(scene_id, list(grasps.values())), strict=True))
    if cfg.paper_cases:
        gm1 = _any_success(scene_id, props, sims)
        found = {key: _any_success(scene_id, proposed[key], sims) for key in set(own_keys.values())}
        for name, p in picks.items():  # an own GM that proposed nothing: no candidate
            p["any_success"] = found[own_keys[name]] if name in own_keys else (
                False if "gm" in p else gm1)  # fmt: skip
    return {"pos": pos, "scene": scene_id, "case_id": case.case_id, "view": v.view_id,
            "n_candidates": m, "grasp_type": props.grasp_type.astype(int).tolist(),
            "scores": scores, "picks": picks, "sims": sims, "waypoints": props.waypoints,
            "trials": len(sims), "seconds": time.perf_counter() - t0}  # fmt: skip


# ---------------------------------------------------------------- the run (parent side)


class _Inline:
    """The executor of ``workers=1``: runs a task when it is submitted, in this process."""

    def __init__(self, ctx: dict) -> None:
        self.ctx = ctx

    def submit(self, fn, *args) -> Future:
        f: Future = Future()
        f.set_result(fn(*args, ctx=self.ctx) if fn is _prepare else fn(*args))
        return f

    def shutdown(self, **_) -> None:
        pass


def _identity(config: GEAConfig, variants: Sequence[Variant], gm) -> dict:
    from ddg.gm._pretrained import default_gm_key

    return {
        "format": "ddg-eval-gea",
        "version": CONFIG_VERSION,
        "split": config.split,
        "seed": config.seed,
        "per_type": config.per_type,
        "full_cases": config.full_cases,
        "hand": config.hand,
        **({"paper_cases": True} if config.paper_cases else {}),  # older runs lack the key
        "gm": "default GM1" if gm is None else repr(gm),
        "variants": [
            {
                "name": v.name,
                "label": v.label,
                "is_em": v.is_em,
                "tuned": v.refine is not None,
                **v.identity,
                # The shipped GM's cache key: a changed demonstration or parameter is a new run.
                **({"own_gm": default_gm_key(v.gm, config.hand)} if v.gm else {}),
            }
            for v in variants
        ],
    }


def _differences(old: dict, new: dict) -> list[str]:
    """What differs between a recorded and a requested identity, one phrase per setting."""
    out = []
    for k in sorted(set(old) - {"variants"} | set(new) - {"variants"}):
        if old.get(k) != new.get(k):
            out.append(f"{k}: recorded {old.get(k)!r}, now {new.get(k)!r}")
    va, vb = old.get("variants", []), new.get("variants", [])
    a, b = [v.get("name") for v in va], [v.get("name") for v in vb]
    if a != b:
        out.append(f"variants: recorded {', '.join(map(str, a))}, now {', '.join(b)}")
        return out
    for x, y in zip(va, vb, strict=True):
        out += [f"variant {x['name']} {f}: recorded {x.get(f)!r}, now {y.get(f)!r}"
                for f in sorted(set(x) | set(y)) if x.get(f) != y.get(f)]  # fmt: skip
    return out


def _open_run(out: Path, ident: dict) -> dict[int, dict]:
    """Check or write ``config.json``; the records of ``cases.jsonl`` by scene position."""
    out.mkdir(parents=True, exist_ok=True)
    cfg_path, cases = out / "config.json", out / "cases.jsonl"
    if cfg_path.is_file():
        old = json.loads(cfg_path.read_text())
        if diff := _differences(old, ident):
            raise ConfigError(
                f"{out} holds an evaluation with other settings ({'; '.join(diff)}); use another "
                "--out, or delete the directory to start again"
            )
    elif cases.is_file() and cases.stat().st_size:
        raise ConfigError(f"{cases} exists without {cfg_path}; delete {out} to start again")
    else:
        tmp = cfg_path.with_suffix(".tmp")
        tmp.write_text(json.dumps(ident, indent=2) + "\n")
        os.replace(tmp, cfg_path)
    records: dict[int, dict] = {}
    if not cases.is_file():
        return records
    raw = cases.read_bytes()
    if raw and not raw.endswith(b"\n"):  # a line cut by a kill: drop it, that case is redone
        with open(cases, "r+b") as f:
            f.truncate(raw.rfind(b"\n") + 1)
        raw = raw[: raw.rfind(b"\n") + 1]
    for n, line in enumerate(raw.decode().splitlines(), 1):
        try:
            r = json.loads(line)
            records[int(r["pos"])] = r
        except (json.JSONDecodeError, KeyError, TypeError, ValueError) as e:
            raise DatasetError(f"{cases}:{n}: not a case record ({e}); delete {out}") from e
    return records


def _pick_outcomes(rec: dict, sims: dict) -> None:
    for p in rec["picks"].values():
        # No hash: the variant's own GM proposed nothing on the case's view (a failed pick).
        p["outcome"], p["cause"] = sims[p["hash"]] if p["hash"] else ("failure", NO_PROPOSAL)


def gea_evaluation(
    variants: Sequence[Variant],
    out: str | os.PathLike,
    config: GEAConfig | None = None,
    gm=None,
    progress: bool = True,
) -> GEAReport:
    """Run (or resume) the evaluation into ``out`` and write its report there.

    Args:
        variants: the variants, e.g. ``[gm_variant(), em_variant("V4", path)]``.
        out: directory of ``config.json``, ``cases.jsonl``, ``report.md``, ``report.json``,
            ``dominance.png`` and ``success_vs_rank.png``.
        gm: a GM1 instead of the shipped one (in this process only: workers=1).

    Raises:
        ConfigError: ``out`` holds a run with other settings (the message names them).
    """
    from ddg.data._generate import plan_scenes
    from ddg.eval._gea_stats import summarise, write_report

    config = config or GEAConfig()
    variants = list(variants)
    names = [v.name for v in variants]
    if not variants or len(set(names)) != len(names):
        raise ConfigError(f"variants need distinct names; got {names}")
    if config.workers > 1:
        if gm is not None:
            raise ConfigError("a custom gm runs in this process only: use workers=1")
        for v in variants:
            try:
                pickle.dumps(v)
            except Exception as e:  # noqa: BLE001 - any pickling failure means the same
                raise ConfigError(f"variant {v.name} cannot go to worker processes ({e}); "
                                  "use workers=1") from e  # fmt: skip
    out = Path(out)
    records = _open_run(out, _identity(config, variants, gm))
    n_scenes = config.max_scenes or 2 * config.n_cases + 50
    scene_ids = plan_scenes(config.split, n_scenes)
    t0 = time.perf_counter()
    ctx = {"variants": variants, "config": config, "gm": gm}
    if config.workers > 1:
        import multiprocessing as mp
        from concurrent.futures import ProcessPoolExecutor

        # Not a Pool: its daemonic workers may not start CoACD's guarded child process.
        ex = ProcessPoolExecutor(config.workers, mp_context=mp.get_context("spawn"),
                                 initializer=_init_worker,
                                 initargs=(variants, config, None))  # fmt: skip
    else:
        ex = _Inline(ctx)
    bar = None
    if progress:
        from tqdm.auto import tqdm

        bar = tqdm(total=config.n_cases, unit="case", desc=f"eval-gea {config.split}")
    trials = 0
    try:
        with open(out / "cases.jsonl", "a") as sink:
            trials = _run(ex, scene_ids, records, config, sink, bar)
    except BaseException:  # Ctrl-C or an error: stop our own workers, keep what was written
        stop_pool(ex)
        raise
    finally:
        if bar is not None:
            bar.close()
    ex.shutdown(wait=True, cancel_futures=True)
    summary = summarise(records, variants, config, scene_ids)
    summary["run"] = {"seconds": time.perf_counter() - t0, "trials_this_run": trials,
                      "workers": config.workers}  # fmt: skip
    files = write_report(summary, out)
    return GEAReport(summary, [r for r in records.values() if "case" in r], files)


def _run(ex, scene_ids, records, config, sink, bar) -> int:
    """Submit scenes in order, assign case numbers in scene order, write finished cases."""
    n, k_full = config.n_cases, config.full_cases
    capacity = 2 * config.workers if config.workers > 1 else 1  # inline: one case at a time
    inflight: dict[Future, tuple[str, int]] = {}
    ready: dict[int, dict] = {}  # prepared, waiting for every earlier scene to be resolved
    waiting: dict[int, tuple] = {}  # full cases waiting for their remaining candidates
    next_pos = assign_pos = case_idx = claimed = trials = 0

    def write(rec: dict) -> None:
        sink.write(json.dumps(rec) + "\n")
        sink.flush()  # a kill loses at most the case in progress
        records[rec["pos"]] = rec

    def tick(rec: dict) -> None:
        if bar is None:
            return
        bar.update(1)
        done = [r for r in records.values() if "picks" in r]
        bar.set_postfix_str(" ".join(
            f"{v} {sum(r['picks'][v]['outcome'] == 'success' for r in done)}/{len(done)}"
            for v in rec["picks"]))  # fmt: skip

    while True:
        while case_idx < n and (assign_pos in ready or assign_pos in records):
            rec = records.get(assign_pos)
            if rec is not None and assign_pos not in ready:
                if "case" in rec:
                    if rec["case"] != case_idx or rec["full"] != (case_idx < k_full):
                        raise DatasetError(
                            f"{sink.name}: scene {rec['scene']} is recorded as case {rec['case']}"
                            f" but comes as case {case_idx} in order; delete the directory"
                        )
                    case_idx, claimed = case_idx + 1, claimed - 1
                    tick(rec)
            else:
                prep = ready.pop(assign_pos)
                if "skipped" in prep:
                    write(prep)
                else:
                    rec = {k: v for k, v in prep.items() if k not in ("sims", "waypoints")}
                    rec["case"], rec["full"] = case_idx, case_idx < k_full
                    _pick_outcomes(rec, prep["sims"])
                    trials += len(prep["sims"])
                    case_idx, claimed = case_idx + 1, claimed - 1
                    if rec["full"]:
                        rest = _full_grasps(prep)
                        waiting[assign_pos] = (rec, prep, rest)
                        f = ex.submit(_simulate, prep["scene"], [g for _, g in rest])
                        inflight[f] = ("rest", assign_pos)
                    else:
                        write(rec)
                        tick(rec)
            assign_pos += 1
        while (len(inflight) < capacity and next_pos < len(scene_ids)
               and case_idx + claimed < n):  # fmt: skip
            if next_pos in records:
                claimed += "case" in records[next_pos]
            else:
                inflight[ex.submit(_prepare, next_pos, scene_ids[next_pos])] = ("prep", next_pos)
                claimed += 1
            next_pos += 1
        if case_idx >= n and not waiting:
            return trials  # scenes still in flight past the n-th case are not needed
        if not inflight:
            if next_pos >= len(scene_ids) and assign_pos >= next_pos:
                return trials  # out of scenes: fewer cases than asked (the report says so)
            continue  # recorded positions still to resolve
        done, _ = wait(list(inflight), return_when=FIRST_COMPLETED)
        for f in sorted(done, key=lambda f: inflight[f][1]):
            kind, pos = inflight.pop(f)
            result = f.result()
            if kind == "prep":
                claimed -= "skipped" in result
                ready[pos] = result
            else:
                rec, prep, rest = waiting.pop(pos)
                sims = dict(prep["sims"])
                sims.update((h, o) for (h, _), o in zip(rest, result, strict=True))
                trials += len(rest)
                hashes = [_hash(w, t) for w, t in zip(prep["waypoints"], rec["grasp_type"],
                                                      strict=True)]  # fmt: skip
                rec["outcomes"] = [sims[h][0] for h in hashes]
                rec["causes"] = [sims[h][1] for h in hashes]
                write(rec)
                tick(rec)


def _full_grasps(prep: dict) -> list[tuple[str, tuple[np.ndarray, int]]]:
    """The candidates of a full case not simulated yet (one per distinct grasp)."""
    rest: dict[str, tuple[np.ndarray, int]] = {}
    for w, t in zip(prep["waypoints"], prep["grasp_type"], strict=True):
        h = _hash(w, t)
        if h not in prep["sims"]:
            rest.setdefault(h, (w, int(t)))
    return list(rest.items())
