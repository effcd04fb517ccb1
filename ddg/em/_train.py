"""train_em: cross-entropy, SGD with momentum, lr halved every 5 epochs, early stopping.

Sources are in memory (``ArraySource``, any indexable of samples: a DataLoader over the
policy's rows of each epoch) or a :class:`~ddg.em.StoreStream` (the store read while training,
bounded memory: each epoch is the stream's plan, batches come from its interleaved blocks).
"""

from __future__ import annotations

import copy
import dataclasses
import logging
import math
import os
from dataclasses import dataclass, field

import numpy as np
import torch
import torch.nn.functional as F
from torch.utils.data import DataLoader, Subset
from tqdm.auto import tqdm

from ddg.em._config import EMConfig, InputNorm
from ddg.em._models import EvaluativeModel, build_model
from ddg.em._sampling import SamplingPolicy
from ddg.em._sources import ArraySource, as_source
from ddg.em._stream import StoreStream
from ddg.errors import ConfigError

__all__ = ["EpochRecord", "TrainResult", "fit_input_norm", "train_em"]

log = logging.getLogger("ddg.em")


@dataclass(frozen=True)
class EpochRecord:
    """Metrics of one epoch (validation on the policy's validation rows)."""

    epoch: int
    lr: float
    train_loss: float
    train_accuracy: float
    val_loss: float
    val_accuracy: float
    confusion: tuple[int, int, int, int]
    """Validation (TP, FP, TN, FN) at threshold 0.5."""
    n_train: int
    val_loss_balanced: float = math.nan
    """Validation loss with both classes weighted equally, as the balanced training sees them."""


_HISTORY_KEYS = ("epoch", "lr", "train_loss", "train_accuracy", "val_loss", "val_loss_balanced",
                 "val_accuracy")  # fmt: skip


@dataclass
class TrainResult:
    """The trained model (best validation loss), its config with the fitted norm, the history."""

    model: EvaluativeModel
    config: EMConfig
    history: list[EpochRecord] = field(default_factory=list)
    best_epoch: int = -1
    stopped_early: bool = False

    def metrics(self) -> dict:
        """JSON-ready summary for a checkpoint sidecar."""
        b = self.history[self.best_epoch] if self.history else None
        return {
            "best_epoch": self.best_epoch,
            "epochs_run": len(self.history),
            "stopped_early": self.stopped_early,
            "val_loss": None if b is None else b.val_loss,
            "val_loss_balanced": None if b is None else b.val_loss_balanced,
            "val_accuracy": None if b is None else b.val_accuracy,
            "val_confusion_tp_fp_tn_fn": None if b is None else list(b.confusion),
            "history": [{k: getattr(r, k) for k in _HISTORY_KEYS} for r in self.history],
        }


def _collate(batch):
    img, g, y = zip(*[(b[0], b[1], b[2]) for b in batch], strict=True)
    return (
        torch.stack([torch.as_tensor(i, dtype=torch.float32) for i in img]),
        torch.stack([torch.as_tensor(x, dtype=torch.float32) for x in g]),
        torch.as_tensor(np.asarray([int(v) for v in y]), dtype=torch.int64),
    )


def fit_input_norm(
    source,
    rows: np.ndarray | None,
    max_samples: int = 4096,
    seed: int = 0,
    policy: SamplingPolicy | None = None,
) -> InputNorm:
    """Per-channel image and per-feature grasp mean/std over ``rows`` of a source (at most
    ``max_samples`` of them). Constant features get std 1 so they pass unchanged.

    A :class:`StoreStream` takes no ``rows``: its statistics come from a seeded balanced draw
    of ``policy`` (:meth:`StoreStream.image_stats`: up to 256 views, one read at a time)."""
    if isinstance(source, StoreStream):
        i_mean, i_std, grasps = source.image_stats(policy, max_samples, seed)
        return _norm(i_mean, i_std.clamp_min(1e-6), grasps.double())
    if rows is None:
        raise ConfigError(f"fit_input_norm of a {type(source).__name__} needs its rows")
    rows = np.unique(rows)
    if len(rows) > max_samples:
        rows = np.random.default_rng(seed).choice(rows, max_samples, replace=False)
    if isinstance(source, ArraySource):
        imgs = source.images[np.unique(source.image_index[rows])]
        grasps = source.grasps[rows]
    else:
        items = [source[int(i)] for i in rows]
        imgs = torch.stack([torch.as_tensor(it[0], dtype=torch.float32) for it in items])
        grasps = torch.stack([torch.as_tensor(it[1], dtype=torch.float32) for it in items])
    imgs, grasps = imgs.double(), grasps.double()
    i_std = imgs.std(dim=(0, 2, 3), unbiased=False).clamp_min(1e-6)
    return _norm(imgs.mean(dim=(0, 2, 3)), i_std, grasps)


def _norm(i_mean: torch.Tensor, i_std: torch.Tensor, grasps: torch.Tensor) -> InputNorm:
    gs = grasps.std(0, unbiased=False)
    gs = torch.where(gs < 1e-6, torch.ones_like(gs), gs)
    return InputNorm(
        tuple(i_mean.tolist()), tuple(i_std.tolist()), tuple(grasps.mean(0).tolist()),
        tuple(gs.tolist()),
    )  # fmt: skip


class _FromTrunk(torch.nn.Module):
    """An EM from its frozen trunk's output on: ``forward(trunk output, grasp)``."""

    def __init__(self, model: EvaluativeModel) -> None:
        super().__init__()
        self.model = model

    def forward(self, t: torch.Tensor, g: torch.Tensor) -> torch.Tensor:
        return self.model.head(self.model.after_trunk(t), g)


def _trunk_outputs(model: EvaluativeModel, source: ArraySource, batch: int = 64) -> ArraySource:
    """``source`` with each view's image replaced by the frozen trunk's output on it: computed
    once for the whole training instead of once per pair and epoch (the trunk has no dropout or
    batch norm, so training and evaluation modes give the same output)."""
    dev = next(model.parameters()).device
    with torch.no_grad():
        out = [
            model.trunk_features(source.images[i : i + batch].to(dev)).cpu()
            for i in range(0, len(source.images), batch)
        ]
    return source.with_images(torch.cat(out))


class _StreamLoader:
    """A stream plan's batches as (image, grasp, label) triples; iterable again (validation
    reads the same plan every epoch, in order)."""

    def __init__(self, stream, plan, batch_size, rng, rank, world) -> None:
        self.stream, self.plan, self.batch_size = stream, plan, batch_size
        self.rng, self.rank, self.world = rng, rank, world

    def __iter__(self):
        for b in self.stream.batches(self.plan, self.batch_size, self.rng, self.rank, self.world):
            yield b.shared, b.rows, b.label


def _dist():
    d = torch.distributed
    if d.is_available() and d.is_initialized():
        return d, d.get_rank(), d.get_world_size()
    return None, 0, 1


def _run(model, loader, opt, device, dist, bar=None) -> tuple[float, float, np.ndarray, float]:
    """One pass; returns mean loss, accuracy, (TP, FP, TN, FN) and the class-balanced loss (the
    mean of the two classes' mean losses); trains when ``opt`` is given."""
    sums = torch.zeros(8, dtype=torch.float64, device=device)
    for img, g, y in loader:
        img, g, y = img.to(device), g.to(device), y.to(device)
        with torch.set_grad_enabled(opt is not None):
            logits = model(img, g)
            each = F.cross_entropy(logits, y, reduction="none")
            loss = each.mean()
        if opt is not None:
            opt.zero_grad(set_to_none=True)
            loss.backward()
            opt.step()
        pred = logits.argmax(1)
        tp = ((pred == 1) & (y == 1)).sum()
        fp = ((pred == 1) & (y == 0)).sum()
        tn = ((pred == 0) & (y == 0)).sum()
        fn = ((pred == 0) & (y == 1)).sum()
        each = each.detach()
        sums += torch.stack(
            [loss.detach() * len(y), torch.tensor(len(y), device=device), tp, fp, tn, fn,
             each[y == 1].sum(), each[y == 0].sum()]
        ).double()  # fmt: skip
        if bar is not None:
            bar.update(len(y))
            bar.set_postfix(
                loss=f"{sums[0] / sums[1]:.4f}", acc=f"{(sums[2] + sums[4]) / sums[1]:.3f}"
            )
    if dist is not None:
        dist.all_reduce(sums)
    n = max(float(sums[1]), 1.0)
    n_pos, n_neg = float(sums[2] + sums[5]), float(sums[3] + sums[4])
    parts = [float(sums[6]) / n_pos] if n_pos else []
    parts += [float(sums[7]) / n_neg] if n_neg else []
    balanced = float(np.mean(parts)) if parts else math.nan
    return (
        float(sums[0]) / n,
        float(sums[2] + sums[4]) / n,
        sums[2:6].long().cpu().numpy(),
        balanced,
    )


def train_em(
    config: EMConfig,
    train_source,
    val_source,
    epochs: int = 30,
    batch_size: int = 64,
    lr: float = 0.01,
    momentum: float = 0.9,
    weight_decay: float = 0.0,
    lr_halve_every: int = 5,
    patience: int = 5,
    balanced_val: bool = True,
    policy: SamplingPolicy | None = None,
    seed: int = 0,
    model: EvaluativeModel | None = None,
    backbone_weights: str | os.PathLike | None = None,
    fit_norm: bool = True,
    device: str | torch.device = "cpu",
    num_workers: int = 0,
    progress: bool = True,
    cache_trunk: bool = True,
) -> TrainResult:
    """Train an EM with the paper's recipe and return the best-validation-loss model.

    Args:
        config: architecture; its ``norm`` is replaced by one fitted on the training rows
            unless ``fit_norm`` is False.
        train_source, val_source: ArraySource, or any indexable of ``(image (3, H, W) float32,
            grasp (G,) float32, label int64[, meta dict with "outcome" and "gm"])``, or a
            :class:`StoreStream` (read while training; ``num_workers`` does not apply to it).
        epochs: maximum epochs; ``patience`` epochs without a lower validation loss stop early.
        lr, momentum, lr_halve_every: SGD from lr 0.01, halved every 5 epochs (the paper's
            "GD optimiser"; momentum 0.9 is our choice, 0 gives plain gradient descent).
        weight_decay: L2 penalty of SGD (the paper does not state one; 0 = none).
        policy: class balancing and colliding-grasp handling (default: the paper's).
        balanced_val: stop early on the class-balanced validation loss (both classes weighted
            equally). The paper stops on the validation loss; its training set is balanced
            and its validation set is not, and a model fitted to a 50/50 prior loses on an
            unbalanced set merely by that prior, so we read "validation loss" under the
            training's balance. False: the plain loss.
        model: continue training this model instead of building one from ``config``.
        backbone_weights: a local ImageNet weights file for the image trunk. Without one, no image
            layer is frozen: the paper froze VGG's conv layers because they came pre-trained
            (section "Evaluative Model Architecture"); frozen random layers would be a fixed
            random projection that discards the image.
        cache_trunk: when the image trunk is frozen (EM1's 13 pre-trained conv layers) and both
            sources are in memory, compute its output once per view and train the rest on it.
            The result equals training without the cache (up to float rounding); it is the
            difference between minutes and hours on a CPU.

    Under an initialised ``torch.distributed`` process group the model is wrapped in
    DistributedDataParallel and each rank takes every world_size-th row of an epoch.
    """
    if epochs < 1 or batch_size < 1 or lr <= 0 or lr_halve_every < 1 or patience < 1:
        raise ConfigError(
            f"epochs {epochs}, batch_size {batch_size}, lr {lr}, lr_halve_every {lr_halve_every} "
            f"and patience {patience} must all be positive"
        )
    policy = policy or SamplingPolicy()
    streamed = isinstance(train_source, StoreStream)
    train_source = train_source if streamed else as_source(train_source)
    if not isinstance(val_source, StoreStream):
        val_source = as_source(val_source)
    rng = np.random.default_rng(seed)
    if isinstance(val_source, StoreStream):
        val_plan = val_source.plan(policy, train=False)
        n_val = val_plan.n_pairs
    else:
        val_rows = policy.val_indices(val_source.tags)
        n_val = len(val_rows)
    pool = None
    if streamed:
        n_pool = train_source.plan(policy, np.random.default_rng(seed)).n_pairs
    else:
        pool = policy.train_indices(train_source.tags, np.random.default_rng(seed))
        n_pool = len(pool)
    if not n_pool or not n_val:
        raise ConfigError(
            f"the sampling policy leaves {n_pool} training and {n_val} validation rows"
        )
    if fit_norm:
        config = config.with_norm(fit_input_norm(train_source, pool, seed=seed, policy=policy))
    if model is None and backbone_weights is None and config.frozen_image_layers:
        log.info("no backbone weights: training all image layers (freezing only pre-trained ones)")
        config = dataclasses.replace(config, frozen_image_layers=0)
    if model is None and backbone_weights is not None and not config.upright:
        log.info("backbone weights: the EM image is turned upright before the trunk")
        config = dataclasses.replace(config, upright=True)
    if model is None:
        model = build_model(config, backbone_weights, seed=seed)
    else:
        model.set_norm(config)
    model.to(device)
    torch.manual_seed(seed)
    dist, rank, world = _dist()
    net = model
    cached = (
        cache_trunk
        and model.trunk_frozen()
        and isinstance(train_source, ArraySource)
        and isinstance(val_source, ArraySource)
    )
    if cached:
        log.info("image trunk frozen: its output is computed once per view")
        model.eval()
        train_source = _trunk_outputs(model, train_source)
        val_source = _trunk_outputs(model, val_source)
        net = _FromTrunk(model)
    if dist is not None:
        net = torch.nn.parallel.DistributedDataParallel(net)
    params = [p for p in model.parameters() if p.requires_grad]
    opt = torch.optim.SGD(params, lr=lr, momentum=momentum, weight_decay=weight_decay)
    sched = torch.optim.lr_scheduler.StepLR(opt, step_size=lr_halve_every, gamma=0.5)
    if isinstance(val_source, StoreStream):
        val_loader = _StreamLoader(val_source, val_plan, batch_size, None, rank, world)
    else:
        val_loader = DataLoader(
            Subset(val_source, val_rows[rank::world].tolist()),
            batch_size,
            collate_fn=_collate,
            num_workers=num_workers,
        )
    result = TrainResult(model, config)
    best, best_state, waited = math.inf, None, 0
    for epoch in range(epochs):
        if streamed:  # the plan is every rank's (shared rng); the interleaving is the rank's own
            plan = train_source.plan(policy, rng)
            n_rows = plan.rank_pairs(rank, world)
            mix = np.random.default_rng([seed, epoch, rank])
            loader = _StreamLoader(train_source, plan, batch_size, mix, rank, world)
        else:
            rows = policy.train_indices(train_source.tags, rng)[rank::world]
            n_rows = len(rows)
            loader = DataLoader(
                Subset(train_source, rows.tolist()),
                batch_size,
                collate_fn=_collate,
                num_workers=num_workers,
            )
        cur_lr = opt.param_groups[0]["lr"]
        bar = tqdm(
            total=n_rows,
            desc=f"epoch {epoch + 1}/{epochs}",
            disable=not progress or rank != 0,
            leave=False,
        )
        net.train()
        tl, ta, _, _ = _run(net, loader, opt, device, dist, bar)
        bar.close()
        net.eval()
        vl, va, conf, vb = _run(net, val_loader, None, device, dist)
        v_stop = vb if balanced_val else vl
        sched.step()
        rec = EpochRecord(
            epoch, cur_lr, tl, ta, vl, va, tuple(int(c) for c in conf), n_rows * world, vb
        )
        result.history.append(rec)
        if rank == 0:
            log.info(
                "epoch %d: lr %.4g train loss %.4f acc %.3f | val loss %.4f "
                "(balanced %.4f) acc %.3f",
                *(epoch + 1, cur_lr, tl, ta, vl, vb, va),
            )
        if v_stop < best:
            best, best_state, waited, result.best_epoch = (
                v_stop,
                copy.deepcopy(model.state_dict()),
                0,
                epoch,
            )
        else:
            waited += 1
            if waited >= patience:
                result.stopped_early = True
                break
    model.load_state_dict(best_state)
    model.eval()
    return result
