"""``ddg train-em``: train an evaluative model on a store with the paper's recipe."""

from __future__ import annotations

import dataclasses
from pathlib import Path
from typing import Literal

from ddg._commands._output import check_suffix, emit_json


@dataclasses.dataclass
class TrainEm:
    """Train EM1/EM2/EM3 on a store (SGD from lr 0.01 halved every 5 epochs, early stopping)."""

    data: Path
    """Store with the training grasps."""
    out: Path
    """Checkpoint to write (.safetensors + JSON sidecar)."""
    arch: Literal["em1", "em2", "em3", "emg"] = "em1"
    """Architecture: em1-em3 (paper section "The Generative Evaluative Architecture"), or emg
    (ours: the cloud read from the hand's frames; needs stored clouds)."""
    preset: Literal["paper", "lite"] = "lite"
    """paper: as published (VGG-16 / ResNet-50 at 224 px); lite: 1/8 width at 112 px, CPU-sized."""
    train_where: str = "split = 'train'"
    """SQL filter of the training grasps."""
    val_data: Path | None = None
    """Store with the validation grasps (default: --data)."""
    val_where: str = "split = 'val'"
    """SQL filter of the validation grasps."""
    views: Literal["paired", "all"] = "paired"
    """Training pairs: each grasp with its stored view (the paper's data set), or with every kept
    view of its scene in that view's camera frame (up to 20x the samples). Validation always
    uses the stored pairing."""
    epochs: int = 30
    """Most epochs (early stopping on the validation loss usually ends sooner)."""
    batch_size: int = 64
    """Batch size."""
    lr: float | None = None
    """Starting learning rate (default: em1-em3 the paper's 0.01 for SGD, halved every 5 epochs;
    emg 0.001 for Adam)."""
    weight_decay: float | None = None
    """L2 penalty (default: em1-em3 0, the paper states none; emg 1e-4)."""
    max_views: int = 6
    """emg with --views all: kept views each training grasp is paired with."""
    members: int = 1
    """emg: MLPs trained independently on the same features and averaged (a deep ensemble)."""
    rank_weight: float = 0.0
    """emg: weight of a within-view ranking loss (top-one softmax over the candidates one view
    saw) added each epoch to the classification loss (0 = off)."""
    stream: bool = False
    """Read the store while training (bounded memory: 64 (scene, view) blocks at a time,
    shuffled across shards; ddg.em.StoreStream) instead of loading every view's image (em1-em3)
    or every pair's features (emg) first. Use it for stores that do not fit in memory."""
    patience: int = 5
    """Epochs without a lower validation loss before training stops."""
    backbone_weights: Path | None = None
    """A local torchvision ImageNet weights file for the backbone (else random initialisation)."""
    frozen_image_layers: int = -1
    """em1/em3: leading VGG conv layers kept frozen, 0-13 (-1: the arch's default, em1 13 as the
    paper, em3 0). With 13 and --backbone-weights the trunk's output is computed once per view."""
    hand: str = "dlr2"
    """Hand of the grasps."""
    seed: int = 0
    """Seed of initialisation and sampling."""
    json: bool = False
    """Print the metrics as JSON."""

    def run(self) -> int:
        from ddg.em import EMConfig, save_checkpoint, train_em
        from ddg.em._store_source import store_source
        from ddg.hands import load_hand

        check_suffix(self.out, (".safetensors", ""), "safetensors weights and a .json sidecar")
        if self.arch == "emg":
            return self._run_emg()
        config = EMConfig.for_hand(  # a bad value is refused before the store is read
            load_hand(self.hand),
            arch=self.arch,
            preset=self.preset,
            frozen_image_layers=self.frozen_image_layers,
        )
        val_root = self.val_data or self.data
        if self.stream:
            from ddg.em import StoreStream

            train = StoreStream(self.data, self.train_where, views=self.views, seed=self.seed)
            val = StoreStream(val_root, self.val_where)
        else:
            train = store_source(self.data, self.train_where, views=self.views)
            val = store_source(val_root, self.val_where)
        result = train_em(
            config,
            train,
            val,
            epochs=self.epochs,
            batch_size=self.batch_size,
            lr=0.01 if self.lr is None else self.lr,
            weight_decay=self.weight_decay or 0.0,
            patience=self.patience,
            seed=self.seed,
            backbone_weights=self.backbone_weights,
            progress=not self.json,
        )
        meta = self._meta(len(train), val_root, len(val), result.metrics())
        meta["backbone_weights"] = str(self.backbone_weights) if self.backbone_weights else None
        path = save_checkpoint(self.out, result.model, result.config, meta)
        return self._report(path, meta, result.best_epoch)

    def _meta(self, n_train: int, val_root: Path, n_val: int, metrics: dict, **train) -> dict:
        """The checkpoint sidecar's record of what was trained on (``train``: extra fields)."""
        from ddg.em._store_source import index_hash

        return {
            "index_hash": index_hash(self.data, self.train_where),
            "train": {
                "data": str(self.data),
                "where": self.train_where,
                "rows": n_train,
                "views": self.views,
                "stream": self.stream,
                **train,
            },  # fmt: skip
            "val": {"data": str(val_root), "where": self.val_where, "rows": n_val},
            "metrics": metrics,
        }

    def _report(self, path, meta: dict, best_epoch: int) -> int:
        if self.json:
            emit_json({"checkpoint": str(path), **meta})
        else:
            m = {k: v for k, v in meta["metrics"].items() if k != "history"}
            print(f"wrote {path}; best epoch {best_epoch}: {m}")
        return 0

    def _run_emg(self) -> int:
        from ddg.em import EMG, EMGConfig, emg_samples, emg_stream, save_checkpoint, train_emg
        from ddg.hands import load_hand

        val_root = self.val_data or self.data
        model = EMG(EMGConfig.for_hand(load_hand(self.hand), members=self.members))
        progress = not self.json
        if self.stream:
            train = emg_stream(model, self.data, self.train_where, self.views, self.max_views,
                               self.seed)  # fmt: skip
            val = emg_stream(model, val_root, self.val_where, "paired")
        else:
            train = emg_samples(model, self.data, self.train_where, self.views, self.max_views,
                                self.seed, progress)  # fmt: skip
            val = emg_samples(model, val_root, self.val_where, "paired", progress=progress)
        result = train_emg(model, train, val, epochs=self.epochs, batch_size=self.batch_size,
                           lr=1e-3 if self.lr is None else self.lr,
                           weight_decay=1e-4 if self.weight_decay is None else self.weight_decay,
                           patience=self.patience, seed=self.seed, progress=progress,
                           rank_weight=self.rank_weight)  # fmt: skip
        meta = self._meta(len(train), val_root, len(val), result.metrics(),
                          max_views=self.max_views, members=self.members,
                          rank_weight=self.rank_weight)  # fmt: skip
        path = save_checkpoint(self.out, result.model, result.model.config, meta)
        return self._report(path, meta, result.best_epoch)
