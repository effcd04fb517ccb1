"""Training EM-G on a store: features per (grasp, view), computed once or streamed; the MLP.

Samples come from the store's kept views and their clouds (``ddg generate`` stores both). Each
grasp of a training scene is paired with up to ``max_views`` kept views of its scene, seeded
(a grasp's outcome does not depend on the camera, so each pair is a sample: the multi-view
pairing of ``store_source(views="all")``); validation pairs each grasp with its stored view, as
the data set does. Features (:meth:`EMG.features`) are deterministic in the grasp and the view,
so they are computed once, one scene at a time, and kept as float16; only the MLP trains. The
class balance and the colliding-grasp handling are the paper's (``SamplingPolicy``), drawn anew
each epoch; early stopping on the class-balanced validation loss, as ``train_em``.

At scale the features do not fit (2.4 KB a pair: 0.9 GB for 361,800 pairs, 34 GB for the paper's
2.4M grasps at 6 views): :func:`emg_stream` gives a :class:`~ddg.em.StoreStream` whose blocks
are encoded by :class:`EMGFeatures` (the per-view caches once per block, then the features of
its grasps in one batch) while training, and ``train_emg`` takes it in place of ``EMGSamples``.
The pairs are the same (the per-scene view choice is this module's draw from the same seed),
the balancing is the policy's per grasp (see ``ddg.em._stream``) and the features are kept in
float32 rather than rounded to float16. The price is time: every epoch recomputes the features
of the pairs it draws (~1.6 ms a pair on two cores) where the in-memory path computes them once.
"""

from __future__ import annotations

import copy
import math
import os
import time
from dataclasses import dataclass, field

import numpy as np
import torch
import torch.nn.functional as F

from ddg.em._emg import EMG, EMGInput, MemberMean, emg_view
from ddg.em._sampling import SamplingPolicy
from ddg.em._sources import SampleTags
from ddg.em._stream import BlockInput, StoreStream
from ddg.errors import ConfigError, DatasetError

__all__ = ["EMGFeatures", "EMGSamples", "emg_samples", "emg_stream", "train_emg"]


@dataclass(eq=False)
class EMGSamples:
    """Precomputed EM-G features of (grasp, view) pairs."""

    features: np.ndarray  # (N, F) float16
    tags: SampleTags
    grasp_id: np.ndarray  # (N,) int64
    scene_id: np.ndarray  # (N,) str
    group: np.ndarray | None = None
    """(N,) int64: the (scene, view) block each pair belongs to: the candidates one view saw,
    which the ranking loss compares with one another."""

    def __len__(self) -> int:
        return len(self.features)


def emg_samples(
    model: EMG,
    root: str | os.PathLike,
    where: str | None,
    pairing: str = "all",
    max_views: int = 6,
    seed: int = 0,
    progress: bool = True,
) -> EMGSamples:
    """Features of the grasps of ``root`` matching ``where`` (see the module docstring).

    ``pairing``: "paired" (each grasp with its stored view) or "all" (with up to ``max_views``
    kept views of its scene). Raises DatasetError for no rows or a store without clouds.
    """
    from ddg.data import Dataset
    from ddg.em._inputs import grasp_vector
    from ddg.em._store_source import in_view_frame, paired_rows

    if pairing not in ("paired", "all"):
        raise ConfigError(f"unknown pairing {pairing!r}; known: paired, all")
    rng = np.random.default_rng(seed)
    feats, outcome, gm, gids, sids, groups = [], [], [], [], [], []
    with Dataset.open(root) as ds:
        cols = ["grasp_id", "scene_id", "view_id", "grasp_type", "outcome", "gm"]
        rows = ds.grasps(where=where, columns=cols, order_by="grasp_id").to_pydict()
        if not rows["grasp_id"]:
            raise DatasetError(f"{root}: no grasps match {where!r}; nothing to train on")
        by_scene: dict[str, list[int]] = {}
        for i, s in enumerate(rows["scene_id"]):
            by_scene.setdefault(s, []).append(i)
        bar = None
        if progress:
            from tqdm import tqdm

            bar = tqdm(total=len(by_scene), desc=f"EM-G features {os.path.basename(root)}",
                       unit="scene")  # fmt: skip
        for scene_id, idx in by_scene.items():
            a = ds.scene_arrays(scene_id)
            if a["clouds"] is None:
                raise DatasetError(f"{root}: scene {scene_id} has no stored clouds; EM-G needs "
                                   "them (ddg generate --cloud-voxel > 0)")  # fmt: skip
            g_rows, v_rows = paired_rows(
                a, [rows["grasp_id"][i] for i in idx], [rows["view_id"][i] for i in idx]
            )
            world = a["traj_world"][g_rows]
            types = np.asarray([rows["grasp_type"][i] for i in idx])
            views = list(range(len(a["views"])))
            if pairing == "all":
                pick = rng.permutation(views)[:max_views]
                pairs = [(k, np.arange(len(idx))) for k in sorted(pick.tolist())]
            else:
                pairs = [(k, np.flatnonzero(v_rows == k)) for k in np.unique(v_rows).tolist()]
            for k, sel in pairs:
                v = a["views"][k]
                ev = emg_view(EMGInput(a["clouds"][k], v.T_world_cam, v.intrinsics), model.config)
                g = grasp_vector(in_view_frame(world[sel], v), types[sel], model.config.n_types)
                with torch.no_grad():
                    f = model.features(ev, torch.as_tensor(g, dtype=torch.float32))
                feats.append(f.numpy().astype(np.float16))
                groups.append(np.full(len(sel), len(groups), np.int64))
                for j in sel.tolist():
                    i = idx[j]
                    outcome.append(rows["outcome"][i])
                    gm.append(str(rows["gm"][i]).lower())
                    gids.append(int(rows["grasp_id"][i]))
                    sids.append(scene_id)
            if bar is not None:
                bar.update(1)
        if bar is not None:
            bar.close()
    return EMGSamples(np.concatenate(feats), SampleTags(np.asarray(outcome, str),
                      np.asarray(gm, str)), np.asarray(gids, np.int64),
                      np.asarray(sids, str), np.concatenate(groups))  # fmt: skip


class EMGFeatures:
    """A :class:`StoreStream` block encoder: EM-G's features of a block's grasps (no shared
    tensor), from the view's stored cloud. Features do not depend on the MLP's weights, so
    they are computed without gradients whatever the model's mode."""

    view_input = "cloud"

    def __init__(self, model: EMG) -> None:
        self.model = model

    def encode(self, block: BlockInput) -> tuple[None, torch.Tensor]:
        from ddg.em._inputs import grasp_vector

        v, c = block.view, self.model.config
        ev = emg_view(EMGInput(block.cloud, v.T_world_cam, v.intrinsics), c)
        g = grasp_vector(block.waypoints, block.grasp_types, c.n_types)
        with torch.no_grad():
            return None, self.model.features(ev, torch.as_tensor(g, dtype=torch.float32))


def emg_stream(
    model: EMG,
    root: str | os.PathLike,
    where: str | None,
    pairing: str = "all",
    max_views: int = 6,
    seed: int = 0,
    open_blocks: int = 64,
) -> StoreStream:
    """The pairs of :func:`emg_samples` as a :class:`StoreStream` whose features are computed
    block by block while training (memory set by ``open_blocks``, not by the store)."""
    if pairing not in ("paired", "all"):
        raise ConfigError(f"unknown pairing {pairing!r}; known: paired, all")
    return StoreStream(root, where, views=pairing,
                       max_views=max_views if pairing == "all" else None,
                       open_blocks=open_blocks, seed=seed, encoder=EMGFeatures(model))  # fmt: skip


@dataclass
class EMGTrainResult:
    """The best-validation model, its per-epoch history and the metrics of that epoch."""

    model: EMG
    history: list[dict] = field(default_factory=list)
    best_epoch: int = 0
    best_epochs: list[int] = field(default_factory=list)
    """Each member's best epoch (one entry for a single MLP)."""
    ensemble: dict | None = None
    """An ensemble's validation figures, assembled (None for a single MLP)."""

    def metrics(self) -> dict:
        first = [h for h in self.history if h.get("member", 0) == 0]
        best = first[self.best_epoch - 1] if first and self.best_epoch else {}
        out = {"best_epoch": self.best_epoch, **best, "history": self.history}
        if self.ensemble is not None:
            out |= {"member_best_epochs": self.best_epochs, "ensemble": self.ensemble}
        return out


def _balanced_loss(logits: torch.Tensor, y: torch.Tensor) -> float:
    per = F.cross_entropy(logits, y, reduction="none")
    parts = [per[y == c].mean() for c in (0, 1) if (y == c).any()]
    return float(sum(parts) / len(parts))


def _train_batches(train, policy: SamplingPolicy, rng, batch_size: int, seed: int, epoch: int):
    """(features, labels) batches of one epoch: a stream's plan, or rows of precomputed ones."""
    if isinstance(train, StoreStream):
        plan = train.plan(policy, rng)
        mix = np.random.default_rng([seed, epoch])
        for b in train.batches(plan, batch_size, mix):
            yield b.rows, b.label
        return
    X = torch.from_numpy(train.features)
    y = torch.from_numpy(train.tags.label.astype(np.int64))
    pool = policy.train_indices(train.tags, rng)
    pool = pool[rng.permutation(len(pool))]
    for s in range(0, len(pool), batch_size):
        b = torch.from_numpy(pool[s : s + batch_size])
        yield X[b].float(), y[b]


def _fit_batches(mlp, opt: torch.optim.Optimizer, batches) -> tuple[float, int]:
    """One pass of Adam steps of the MLP over ``(features, labels)`` batches; returns the
    summed loss and the number of samples."""
    mlp.train()
    total, n = 0.0, 0
    for X, y in batches:
        loss = F.cross_entropy(mlp(X), y)
        opt.zero_grad()
        loss.backward()
        opt.step()
        total, n = total + loss.item() * len(y), n + len(y)
    return total, n


def _rank_pass(mlp, opt, train: EMGSamples, rng, weight: float, per_step: int = 16) -> float:
    """One pass of the within-view ranking loss over every (scene, view) block that has both a
    success and a failure: the cross-entropy between the softmax of the block's success margins
    (logit success − logit failure) and the uniform distribution over its successes (a
    ListNet-style top-one loss). Every candidate of the block takes part, table collisions
    included, as in the evaluation. ``per_step`` blocks per Adam step; returns the mean loss."""
    y = train.tags.label
    order = np.argsort(train.group, kind="stable")
    blocks = np.split(order, np.flatnonzero(np.diff(train.group[order])) + 1)
    blocks = [b for b in blocks if 0 < y[b].sum() < len(b)]
    blocks = [blocks[i] for i in rng.permutation(len(blocks))]
    X = torch.from_numpy(train.features)
    mlp.train()
    total = 0.0
    for s in range(0, len(blocks), per_step):
        part = blocks[s : s + per_step]
        logits = mlp(X[np.concatenate(part)].float())
        margin = (logits[:, 1] - logits[:, 0]).split([len(b) for b in part])
        loss = 0.0
        for m, b in zip(margin, part, strict=True):
            t = torch.as_tensor(y[b], dtype=torch.float32)
            loss = loss - (t / t.sum() * F.log_softmax(m, 0)).sum()
        loss = loss / len(part)
        opt.zero_grad()
        (weight * loss).backward()
        opt.step()
        total += loss.item() * len(part)
    return total / max(len(blocks), 1)


@torch.no_grad()
def _val_logits(mlp, val, policy: SamplingPolicy) -> tuple[torch.Tensor, torch.Tensor]:
    """Logits of an MLP (or an ensemble's MemberMean) on the validation rows, and their labels."""
    if isinstance(val, StoreStream):
        plan = val.plan(policy, train=False)
        parts = [(mlp(b.rows), b.label) for b in val.batches(plan, 4096)]
        return torch.cat([p[0] for p in parts]), torch.cat([p[1] for p in parts])
    vrows = policy.val_indices(val.tags)
    Xv = torch.from_numpy(val.features[vrows].astype(np.float32))
    yv = torch.from_numpy(val.tags.label[vrows].astype(np.int64))
    lv = torch.cat([mlp(Xv[s : s + 4096]) for s in range(0, len(Xv), 4096)])
    return lv, yv


def train_emg(
    model: EMG,
    train: EMGSamples | StoreStream,
    val: EMGSamples | StoreStream,
    epochs: int = 30,
    batch_size: int = 256,
    lr: float = 1e-3,
    weight_decay: float = 1e-4,
    patience: int = 5,
    policy: SamplingPolicy | None = None,
    seed: int = 0,
    progress: bool = True,
    rank_weight: float = 0.0,
) -> EMGTrainResult:
    """Train EM-G's MLP with Adam; returns the best-val-loss model.

    ``train`` / ``val``: precomputed :class:`EMGSamples`, or streams (:func:`emg_stream`) whose
    features are computed while training. Adam (lr 1e-3, weight decay 1e-4) is our choice for
    this small MLP; the balancing of each epoch's rows is the paper's (``SamplingPolicy``),
    early stopping on the class-balanced validation loss (as ``train_em``, see there for why).

    An ensemble (``EMGConfig.members`` > 1) trains each member on its own: seed ``seed + k``
    for its balancing draws, batch order and dropout, its own early stopping. The features are
    shared (they do not depend on the MLP). The history then holds every member's epochs (key
    ``member``), and ``metrics()`` adds the assembled ensemble's validation figures.

    ``rank_weight`` > 0 adds, after each epoch's classification pass, a pass of a within-view
    ranking loss (:func:`_rank_pass`): the evaluation picks the top candidate among those one
    view saw, which a per-grasp loss optimises only indirectly. Precomputed samples only.
    """
    if epochs < 1 or batch_size < 1 or lr <= 0 or patience < 1 or rank_weight < 0:
        raise ConfigError(
            f"epochs {epochs}, batch_size {batch_size}, lr {lr} and patience {patience} must "
            f"all be positive, rank_weight {rank_weight} not negative"
        )
    if rank_weight and getattr(train, "group", None) is None:
        raise ConfigError("rank_weight needs precomputed EMGSamples (with their view groups)")
    policy = policy or SamplingPolicy()
    members = list(model.mlp.members) if isinstance(model.mlp, MemberMean) else [model.mlp]
    result = EMGTrainResult(model)
    for k, mlp in enumerate(members):
        hist, best_epoch = _train_mlp(mlp, train, val, epochs, batch_size, lr, weight_decay,
                                      patience, policy, seed + k, progress, rank_weight,
                                      f"EM-G member {k + 1}/{len(members)}" if len(members) > 1
                                      else "EM-G")  # fmt: skip
        result.history += [{**h, "member": k} for h in hist] if len(members) > 1 else hist
        result.best_epochs.append(best_epoch)
    result.best_epoch = result.best_epochs[0]
    model.eval()
    if len(members) > 1:
        lv, yv = _val_logits(model.mlp, val, policy)
        result.ensemble = {"val_loss_balanced": _balanced_loss(lv, yv),
                           "val_accuracy": float((lv.argmax(1) == yv).float().mean())}  # fmt: skip
    return result


def _train_mlp(mlp, train, val, epochs, batch_size, lr, weight_decay, patience, policy, seed,
               progress, rank_weight, name) -> tuple[list[dict], int]:  # fmt: skip
    """Adam on one MLP with early stopping; leaves its best state loaded."""
    torch.manual_seed(seed)
    rng = np.random.default_rng(seed)
    opt = torch.optim.Adam(mlp.parameters(), lr=lr, weight_decay=weight_decay)
    history: list[dict] = []
    best, best_state, waited, best_epoch = math.inf, None, 0, 0
    for epoch in range(1, epochs + 1):
        t0 = time.perf_counter()
        total, n = _fit_batches(mlp, opt, _train_batches(train, policy, rng, batch_size, seed,
                                                        epoch))  # fmt: skip
        rank = _rank_pass(mlp, opt, train, rng, rank_weight) if rank_weight else None
        mlp.eval()
        lv, yv = _val_logits(mlp, val, policy)
        vloss = _balanced_loss(lv, yv)
        acc = float(((lv.argmax(1) == yv).float()).mean())
        rec = {"epoch": epoch, "train_loss": total / max(n, 1), "val_loss_balanced": vloss,
               "val_accuracy": acc, "seconds": time.perf_counter() - t0}  # fmt: skip
        if rank is not None:
            rec["train_rank_loss"] = rank
        history.append(rec)
        if progress:
            line = f"train {rec['train_loss']:.4f}  val (balanced) {vloss:.4f}  val acc {acc:.3f}"
            print(f"{name} epoch {epoch}: {line}  {rec['seconds']:.1f} s", flush=True)
        if vloss < best - 1e-5:
            best, best_state, waited = vloss, copy.deepcopy(mlp.state_dict()), 0
            best_epoch = epoch
        else:
            waited += 1
            if waited >= patience:
                break
    if best_state is not None:
        mlp.load_state_dict(best_state)
    mlp.eval()
    return history, best_epoch
