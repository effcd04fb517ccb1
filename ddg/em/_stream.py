"""Training samples streamed from a ddg store: bounded memory, shuffled across shards.

:func:`~ddg.em._store_source.store_source` (and EM-G's ``emg_samples``) read every view image
(every pair's features) of the matched grasps into memory before training: about 0.6 MB per
view, so 24 GB for 200k grasps of 20-view scenes. A :class:`StoreStream` keeps a compact index
in memory and reads the arrays while it trains; memory is set by ``open_blocks``, not by the store.

What stays in memory is O(grasps) but small (``ddg.em._stream_index``: about 63 bytes a grasp
and 140 a kept view, read from the index as streamed batches): per grasp its id, scene, view,
type and outcome/gm tags; per scene its shard, rows and view poses.

A **block** is one (scene, view) with the grasps of this epoch paired with it. Blocks are the
unit of reading because both inputs are per view: the EM image (computed from the stored DDG
depth PNG, ~30 ms) and EM-G's distance field and z-buffer (~25 ms) are made once per block and
shared by its grasps; a block's trajectories are one slice of its scene's rows.

An **epoch** (:meth:`StoreStream.plan`): the :class:`SamplingPolicy` draws grasps (the paper's
balancing, unchanged; see below), each drawn grasp expands into its pairs (its stored view, or
each chosen view of its scene), and the blocks are visited in a fresh random permutation.
:meth:`StoreStream.batches` holds at most ``open_blocks`` blocks at a time; each batch is drawn
uniformly from the union of their unused pairs (a multivariate-hypergeometric split of the batch
over the open blocks, then the next pairs of each block's own shuffled order); an exhausted
block is dropped and the next one opened. So consecutive samples come from up to
``open_blocks`` views of different scenes and shards, every drawn pair is yielded exactly once,
and nothing but the open blocks and the batch being built is held. The same seed gives the
same order, bit for bit.

**Balancing per grasp.** The policy draws grasps, not (grasp, view) pairs: every pair of a
grasp has its outcome, so the per-class shares are the policy's, and when scenes keep equal
numbers of views the pair counts per class are exactly the in-memory path's (up to the rounding
of the collided share). Drawing per grasp also keeps the policy's per-sample tags (~44 bytes)
at one per grasp instead of one per pair (20x at 20 views).

Validation plans (``train=False``) take the policy's validation grasps in store order, unshuffled.
Under ``torch.distributed`` each rank takes every ``world``-th block of the permutation and stops
at the smallest rank's pair count, so all ranks run the same number of batches.
"""

from __future__ import annotations

import math
import os
from collections import OrderedDict
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Protocol

import numpy as np
import torch

from ddg.em._sampling import SamplingPolicy
from ddg.em._sources import SampleTags
from ddg.em._store_source import VIEW_PAIRINGS, in_view_frame
from ddg.em._stream_index import StoreIndex
from ddg.errors import ConfigError, DatasetError

__all__ = ["BlockInput", "EpochPlan", "ImageEncoder", "StoreStream", "StreamBatch", "interleave"]

_OPEN_SHARDS = 16
"""Shard readers kept open (zarr group handles; a few kB each)."""


def interleave(
    sizes: np.ndarray,
    order: np.ndarray,
    open_blocks: int,
    batch_size: int,
    rng: np.random.Generator | None,
) -> Iterator[tuple[np.ndarray, np.ndarray, list[int], bool]]:
    """The visiting schedule of blocks of ``sizes`` pairs, opened in ``order``.

    Yields draw rounds ``(block ids (n,), positions (n,), closed block ids, batch ends)``: the
    samples of a round, each a position in ``[0, sizes[block])``, the blocks exhausted by it
    (drop them before the next round) and whether the round completes a batch of
    ``batch_size`` (or is the epoch's last). At most ``open_blocks`` blocks are open at once.
    With an ``rng``, each round splits its draw over the open blocks multivariate-
    hypergeometrically and takes each block's positions from its own random permutation; with
    None, blocks are read through in order (validation).
    """
    if open_blocks < 1 or batch_size < 1:
        raise ConfigError(f"open_blocks {open_blocks} and batch_size {batch_size} must be >= 1")
    sizes = np.asarray(sizes, np.int64)
    queue = [int(b) for b in np.asarray(order, np.int64) if sizes[b] > 0]
    nxt = 0
    ids: list[int] = []
    perms: list[np.ndarray] = []
    used: list[int] = []
    need = batch_size
    while True:
        while len(ids) < open_blocks and nxt < len(queue):
            b = queue[nxt]
            nxt += 1
            ids.append(b)
            perms.append(rng.permutation(sizes[b]) if rng is not None else np.arange(sizes[b]))
            used.append(0)
        if not ids:
            return
        left = np.asarray([sizes[b] - u for b, u in zip(ids, used, strict=True)], np.int64)
        take = min(need, int(left.sum()))
        if rng is not None:
            counts = rng.multivariate_hypergeometric(left, take)
        else:
            before = np.concatenate([[0], np.cumsum(left)[:-1]])
            counts = np.clip(take - before, 0, left)
        blocks, pos = [], []
        for j in np.flatnonzero(counts).tolist():
            c = int(counts[j])
            blocks.append(np.full(c, ids[j], np.int64))
            pos.append(perms[j][used[j] : used[j] + c])
            used[j] += c
        gone = [j for j, b in enumerate(ids) if used[j] == sizes[b]]
        closed = [ids[j] for j in gone]
        for j in reversed(gone):
            del ids[j], perms[j], used[j]
        need -= take
        end = need == 0 or (not ids and nxt == len(queue))
        if end:
            need = batch_size
        yield np.concatenate(blocks), np.concatenate(pos).astype(np.int64), closed, end


@dataclass(frozen=True)
class BlockInput:
    """What an encoder receives for one block: one view and the grasps paired with it."""

    view: object
    """The ``ddg.sensing.View`` (camera pose, intrinsics, view id)."""
    waypoints: np.ndarray
    """(m, 10, 7 + D) float32 waypoints in the view's camera frame (OpenCV)."""
    grasp_types: np.ndarray
    """(m,) int grasp-type indices."""
    depth: np.ndarray | None
    """(224, 224) uint16 stored DDG depth PNG (encoders with ``view_input == "image"``)."""
    cloud: np.ndarray | None
    """(P, 3) float32 stored object cloud, world frame (``view_input == "cloud"``)."""


class BlockEncoder(Protocol):
    """Turns a block into model inputs: a tensor shared by its samples (or None) and rows."""

    view_input: str
    """"image" (reads the depth PNG) or "cloud" (reads the stored cloud)."""

    def encode(self, block: BlockInput) -> tuple[torch.Tensor | None, torch.Tensor]: ...


class ImageEncoder:
    """EM1-EM3 inputs: the EM image from the stored DDG depth PNG (as ``store_source``) shared by
    the block, and the (m, G) camera-frame grasp vectors."""

    view_input = "image"

    def encode(self, block: BlockInput) -> tuple[torch.Tensor, torch.Tensor]:
        from ddg.em._inputs import grasp_vector
        from ddg.sensing import em_image_from_ddg

        img = em_image_from_ddg(block.depth, block.view.intrinsics)
        shared = torch.from_numpy(np.ascontiguousarray(img.transpose(2, 0, 1)))
        return shared, torch.from_numpy(grasp_vector(block.waypoints, block.grasp_types))


@dataclass(frozen=True, eq=False)
class EpochPlan:
    """One epoch's blocks: block ``b`` is view row ``view[b]`` of the stream's index with the
    grasps ``members[lo[b]:hi[b]]`` (rows of the index; repeats where over-sampled)."""

    view: np.ndarray  # (B,) int64
    lo: np.ndarray  # (B,) int64
    hi: np.ndarray  # (B,) int64
    members: np.ndarray  # (M,) int64
    order: np.ndarray  # (B,) int64, the visiting order
    shuffled: bool

    @property
    def sizes(self) -> np.ndarray:
        return self.hi - self.lo

    @property
    def n_pairs(self) -> int:
        """(grasp, view) samples of the epoch."""
        return int(self.sizes.sum())

    def rank_pairs(self, rank: int, world: int) -> int:
        """Samples rank ``rank`` of ``world`` yields: its blocks' pairs, capped at the least
        of all ranks so every rank runs the same number of batches."""
        return min(int(self.sizes[self.order[r::world]].sum()) for r in range(world))


@dataclass(frozen=True, eq=False)
class StreamBatch:
    """One batch: ``shared`` (B, ...) per-view inputs (EM images; None for EM-G), ``rows``
    (B, K) per-pair inputs (grasp vectors or EM-G features), labels and the pairs' keys."""

    shared: torch.Tensor | None
    rows: torch.Tensor
    label: torch.Tensor  # (B,) int64
    grasp_id: np.ndarray  # (B,) int64
    view_id: np.ndarray  # (B,) int32

    def __len__(self) -> int:
        return len(self.label)


@dataclass(eq=False)
class _Block:
    shared: torch.Tensor | None
    rows: torch.Tensor  # (U, K) for the block's distinct grasps
    inv: np.ndarray  # (m,) member -> row
    members: np.ndarray  # (m,) index rows


class StoreStream:
    """The grasps of the store at ``root`` matching ``where`` (SQL), streamed while training.

    See the module docstring for the design. Labels: success → 1; failure and collided → 0.

    Args:
        root: a ddg store.
        where: SQL filter over the grasps columns (as ``Dataset.grasps``).
        views: "paired" (each grasp with its stored view and its stored camera-frame
            trajectory, as ``store_source``) or "all" (with each chosen view of its scene, the
            world trajectory in that view's frame).
        max_views: with "all": views per scene, chosen once per scene from ``seed`` exactly as
            ``emg_samples`` chooses them (None: every kept view, as ``store_source``).
        open_blocks: most (scene, view) blocks held at once, and the number of views a batch
            mixes. Memory ≈ open_blocks × (one EM image, 0.6 MB, + the block's grasp rows).
        seed: seed of the per-scene view choice.
        encoder: turns blocks into model inputs (default :class:`ImageEncoder`, EM1-EM3).
    """

    def __init__(
        self,
        root: str | os.PathLike,
        where: str | None = None,
        views: str = "paired",
        max_views: int | None = None,
        open_blocks: int = 64,
        seed: int = 0,
        encoder: BlockEncoder | None = None,
    ) -> None:
        if views not in VIEW_PAIRINGS:
            raise ConfigError(f"unknown view pairing {views!r}; known: {', '.join(VIEW_PAIRINGS)}")
        if max_views is not None and max_views < 1:
            raise ConfigError(f"max_views must be >= 1 or None (every view); got {max_views}")
        if open_blocks < 1:
            raise ConfigError(f"open_blocks must be >= 1; got {open_blocks}")
        self.root = Path(root)
        self.views = views
        self.open_blocks = int(open_blocks)
        self.encoder = encoder or ImageEncoder()
        self.index = StoreIndex(self.root, where, views, max_views, seed,
                                needs_cloud=self.encoder.view_input == "cloud")  # fmt: skip
        self.peak_open_blocks = 0
        """Most blocks held at once during the last :meth:`batches` pass (≤ open_blocks)."""
        self._shards: OrderedDict[int, object] = OrderedDict()

    @property
    def tags(self) -> SampleTags:
        """(N,) per-grasp tags (the policy draws grasps; each expands into its pairs)."""
        return self.index.tags

    @property
    def grasp_ids(self) -> np.ndarray:
        """(N,) int64 grasp ids, ascending: the rows :meth:`plan` draws from."""
        return self.index.gid

    def __len__(self) -> int:
        """(grasp, view) pairs before balancing: one per grasp, or its scene's chosen views."""
        return self.index.n_pairs

    def __repr__(self) -> str:
        return (f"StoreStream({str(self.root)!r}, {len(self.index.gid)} grasps, {len(self)} "
                f"pairs, views={self.views!r}, open_blocks={self.open_blocks})")  # fmt: skip

    def plan(
        self,
        policy: SamplingPolicy | None = None,
        rng: np.random.Generator | None = None,
        train: bool = True,
    ) -> EpochPlan:
        """One epoch's blocks. ``train``: the policy's balanced draw (needs ``rng``), blocks in a
        random order; else its validation grasps, blocks in store order."""
        policy, ix = policy or SamplingPolicy(), self.index
        if train:
            if rng is None:
                raise ConfigError("a training plan needs rng (a numpy Generator)")
            occ = policy.train_indices(ix.tags, rng)
        else:
            occ = policy.val_indices(ix.tags)
        occ = np.asarray(occ, np.int64)
        key = (ix.gview if self.views == "paired" else ix.scene)[occ].astype(np.int64)
        srt = np.argsort(key, kind="stable")
        members, k = occ[srt], key[srt]
        starts = np.flatnonzero(np.r_[True, k[1:] != k[:-1]]) if len(k) else np.zeros(0, int)
        ends = np.r_[starts[1:], len(k)].astype(np.int64)
        if self.views == "paired":
            view, lo, hi = k[starts], starts.astype(np.int64), ends
        else:  # one block per chosen view of each drawn scene, all sharing its grasps
            scenes = k[starts]
            n = ix.pairs_per_scene[scenes]
            rep = np.repeat(np.arange(len(scenes)), n)
            first = np.repeat(np.cumsum(n) - n, n)
            view = ix.pick[np.repeat(ix.pick_start[scenes], n) + np.arange(n.sum()) - first]
            lo, hi = starts[rep].astype(np.int64), ends[rep]
        order = rng.permutation(len(view)) if train else np.arange(len(view))
        return EpochPlan(view.astype(np.int64), lo, hi, members, order.astype(np.int64), train)

    def batches(
        self,
        plan: EpochPlan,
        batch_size: int,
        rng: np.random.Generator | None = None,
        rank: int = 0,
        world: int = 1,
    ) -> Iterator[StreamBatch]:
        """The plan's pairs in batches (see the module docstring). ``rng``: the interleaving's
        generator (None: read through in order, e.g. validation)."""
        if batch_size < 1:
            raise ConfigError(f"batch_size must be >= 1; got {batch_size}")
        if not 0 <= rank < world:
            raise ConfigError(f"rank {rank} must be in [0, world {world})")
        cap = plan.rank_pairs(rank, world)
        loaded: dict[int, _Block] = {}
        pieces: list[tuple] = []
        emitted = 0
        self.peak_open_blocks = 0
        schedule = interleave(plan.sizes, plan.order[rank::world], self.open_blocks, batch_size,
                              rng)  # fmt: skip
        for blocks, pos, closed, end in schedule:
            for b in np.unique(blocks).tolist():
                if b not in loaded:
                    loaded[b] = self._load(int(plan.view[b]), plan.members[plan.lo[b] : plan.hi[b]])
            self.peak_open_blocks = max(self.peak_open_blocks, len(loaded))
            pieces.append(self._take(plan, loaded, blocks, pos))
            for b in closed:
                del loaded[b]
            if end:
                batch = _collate(pieces)
                pieces = []
                if emitted + len(batch) >= cap:
                    if cap > emitted:
                        yield _head(batch, cap - emitted)
                    return
                emitted += len(batch)
                yield batch

    def _take(self, plan: EpochPlan, loaded: dict, blocks: np.ndarray, pos: np.ndarray) -> tuple:
        """One round's samples: (shared tensor, count) runs, rows, labels, grasp and view ids."""
        shared, rows, grasp = [], [], []
        cuts = np.flatnonzero(np.r_[True, blocks[1:] != blocks[:-1], True])
        for a, z in zip(cuts[:-1].tolist(), cuts[1:].tolist(), strict=True):
            blk = loaded[int(blocks[a])]
            p = pos[a:z]
            rows.append(blk.rows[torch.from_numpy(blk.inv[p])])
            if blk.shared is not None:
                shared.append((blk.shared, z - a))
            grasp.append(blk.members[p])
        g = np.concatenate(grasp)
        views = np.repeat(plan.view[blocks[cuts[:-1]]], np.diff(cuts))
        return (shared, torch.cat(rows), torch.from_numpy(self.index.label(g)),
                self.index.gid[g], self.index.vid[views])  # fmt: skip

    def _shard(self, code: int):
        from ddg.data._arrays import ShardArrays
        from ddg.data._layout import Layout

        if code in self._shards:
            self._shards.move_to_end(code)
        else:
            path = Layout(self.root).array_group(self.index.shard_names[code])
            self._shards[code] = ShardArrays(path)
            if len(self._shards) > _OPEN_SHARDS:
                self._shards.popitem(last=False)
        return self._shards[code]

    def _read(self, shard, name: str, start: int, stop: int, scene: int) -> np.ndarray:
        out = shard.rows(name, start, stop)
        if out is None:
            raise DatasetError(f"scene {self.index.scene_id[scene]}: its array group "
                               f"{shard.path} lacks {name} (the store is damaged)")  # fmt: skip
        return out

    def _load(self, v: int, members: np.ndarray) -> _Block:
        """Read and encode view row ``v`` with the grasps ``members`` (index rows)."""
        from ddg.sensing import View

        ix = self.index
        s = int(ix.view_scene[v])
        shard = self._shard(int(ix.scene_shard[s]))
        u, inv = np.unique(members, return_inverse=True)
        rows = ix.grasp_row[s] + ix.row_in_scene(u)
        r0, r1 = int(rows.min()), int(rows.max()) + 1
        name = "traj_cam" if self.views == "paired" else "traj_world"
        traj = self._read(shard, name, r0, r1, s)[rows - r0]
        view = View(ix.T[v], ix.intrinsics[ix.intr_code[v]], int(ix.vid[v]))
        if self.views != "paired":
            traj = in_view_frame(traj, view)
        depth = cloud = None
        vr = int(ix.view_row[s] + v - ix.view_start[s])
        if self.encoder.view_input == "cloud":
            off = self._read(shard, "cloud_offsets", vr, vr + 2, s)
            cloud = self._read(shard, "cloud_points", int(off[0]), int(off[1]), s)
        else:
            depth = self._read(shard, "depth", vr, vr + 1, s)[0]
        shared, enc = self.encoder.encode(BlockInput(view, traj, ix.type[u], depth, cloud))
        return _Block(shared, enc, inv.reshape(-1).astype(np.int64), members)

    def image_stats(
        self,
        policy: SamplingPolicy | None = None,
        max_samples: int = 4096,
        seed: int = 0,
        max_blocks: int = 256,
    ) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """Per-channel image mean and std (float64, over the pixels of up to ``max_blocks``
        random blocks of a seeded training plan, each view weighted equally as
        ``fit_input_norm`` weighs distinct images) and (K, G) grasp vectors of up to
        ``max_samples`` of their pairs, for the input norm. One block is held at a time."""
        rng = np.random.default_rng(seed)
        plan = self.plan(policy, rng)
        if not len(plan.view):
            raise ConfigError("the sampling policy leaves no training pairs to fit a norm on")
        pick = np.sort(rng.choice(len(plan.view), min(len(plan.view), max_blocks), replace=False))
        per = math.ceil(max_samples / len(pick))
        s1 = torch.zeros(3, dtype=torch.float64)
        s2 = torch.zeros(3, dtype=torch.float64)
        n_px, grasps = 0, []
        for b in pick.tolist():
            m = plan.members[plan.lo[b] : plan.hi[b]]
            blk = self._load(int(plan.view[b]), rng.choice(m, min(per, len(m)), replace=False))
            if blk.shared is None:
                raise ConfigError("image_stats needs an image encoder (EM1-EM3)")
            img = blk.shared.double()
            s1 += img.sum(dim=(1, 2))
            s2 += (img * img).sum(dim=(1, 2))
            n_px += img.shape[1] * img.shape[2]
            grasps.append(blk.rows[torch.from_numpy(blk.inv)])
        mean = s1 / n_px
        std = (s2 / n_px - mean * mean).clamp_min(0.0).sqrt()
        return mean, std, torch.cat(grasps)[:max_samples]


def _collate(pieces: list[tuple]) -> StreamBatch:
    label = torch.cat([p[2] for p in pieces])
    runs = [r for p in pieces for r in p[0]]
    shared = None
    if runs:  # one copy of each view's tensor per sample, straight into the batch; in numpy:
        # torch's OpenMP copy took 0.5 s for a 38 MB batch on a busy two-core machine (numpy 15 ms)
        out = np.empty((len(label), *runs[0][0].shape), dtype=runs[0][0].numpy().dtype)
        i = 0
        for t, c in runs:
            out[i : i + c] = t.numpy()
            i += c
        shared = torch.from_numpy(out)
    return StreamBatch(
        shared,
        torch.cat([p[1] for p in pieces]),
        label,
        np.concatenate([p[3] for p in pieces]),
        np.concatenate([p[4] for p in pieces]),
    )


def _head(b: StreamBatch, n: int) -> StreamBatch:
    return StreamBatch(None if b.shared is None else b.shared[:n], b.rows[:n], b.label[:n],
                       b.grasp_id[:n], b.view_id[:n])  # fmt: skip
