"""Training sources: (image, grasp, label, tags) samples, from arrays or any torch Dataset.

A sample is ``(image (3, H, W) float32, grasp (G,) float32, label int64, meta)`` where ``meta``
is a dict with ``outcome`` ("success" | "failure" | "collided") and ``gm`` ("gm1" | "gm2" | ...).
The sampling policy reads only the tags, so sources expose them without loading images.
"""

from __future__ import annotations

import copy
from dataclasses import dataclass

import numpy as np
import torch
from torch.utils.data import Dataset

from ddg.errors import ConfigError, DatasetError, known

__all__ = ["OUTCOMES", "ArraySource", "SampleTags", "as_source"]

#: Sample outcomes; "collided" (with the table) is a failure (label 0).
OUTCOMES = ("success", "failure", "collided")


@dataclass(frozen=True)
class SampleTags:
    """Per-sample tags of a source, as the sampling policy sees them."""

    outcome: np.ndarray
    """(N,) str: "success", "failure" or "collided"."""
    gm: np.ndarray
    """(N,) str: the generative model that proposed the grasp ("gm1", "gm2", ...)."""

    def __post_init__(self) -> None:
        o = np.asarray(self.outcome).astype(str)
        g = np.asarray(self.gm).astype(str)
        if o.ndim != 1 or o.shape != g.shape:
            raise ConfigError(f"tags: outcome {o.shape} and gm {g.shape} must be equal (N,) arrays")
        bad = set(np.unique(o)) - set(OUTCOMES)
        if bad:
            raise ConfigError(f"unknown outcome tag(s) {known(bad)}; known: {known(OUTCOMES)}")
        object.__setattr__(self, "outcome", o)
        object.__setattr__(self, "gm", g)

    def __len__(self) -> int:
        return len(self.outcome)

    @property
    def label(self) -> np.ndarray:
        """(N,) int64: 1 for success, 0 for failure and collided."""
        return (self.outcome == "success").astype(np.int64)


class ArraySource(Dataset):
    """Samples over in-memory arrays; many grasps share one view's image.

    Args:
        images: (V, 224, 224, 3) HWC (as ``em_image`` returns) or (V, 3, H, W) float32.
        image_index: (N,) int, the image row of each grasp.
        grasps: (N, G) float32 camera-frame grasp vectors (G = 280 for dlr2).
        outcome: (N,) str tags (see OUTCOMES); labels follow from them.
        gm: (N,) str tags; default all "gm1".
    """

    def __init__(self, images, image_index, grasps, outcome, gm=None) -> None:
        images = np.asarray(images, dtype=np.float32)
        if images.ndim == 4 and images.shape[-1] == 3 and images.shape[1] != 3:
            images = np.ascontiguousarray(images.transpose(0, 3, 1, 2))
        if images.ndim != 4 or images.shape[1] != 3:
            raise ConfigError(
                f"images have shape {images.shape}; expected (V, 224, 224, 3) or (V, 3, H, W)"
            )
        self.images = torch.from_numpy(images)
        self.image_index = np.asarray(image_index, dtype=np.int64)
        self.grasps = torch.from_numpy(np.asarray(grasps, dtype=np.float32))
        n = len(self.image_index)
        if self.grasps.ndim != 2 or len(self.grasps) != n:
            raise ConfigError(f"grasps have shape {tuple(self.grasps.shape)}; expected ({n}, G)")
        if n and (self.image_index.min() < 0 or self.image_index.max() >= len(images)):
            raise ConfigError(f"image_index must lie in [0, {len(images)})")
        self.tags = SampleTags(outcome, np.full(n, "gm1") if gm is None else gm)
        if len(self.tags) != n:
            raise ConfigError(f"{len(self.tags)} tags for {n} grasps")
        self.labels = torch.from_numpy(self.tags.label)

    def __len__(self) -> int:
        return len(self.image_index)

    def __getitem__(self, i: int):
        i = int(i)
        meta = {"outcome": str(self.tags.outcome[i]), "gm": str(self.tags.gm[i])}
        return self.images[self.image_index[i]], self.grasps[i], self.labels[i], meta

    def with_images(self, images: torch.Tensor) -> ArraySource:
        """The same samples over other per-view arrays, row for row (e.g. the outputs of a
        frozen image trunk, which need not have 3 channels)."""
        if len(images) != len(self.images):
            raise ConfigError(f"{len(images)} per-view rows for {len(self.images)} images")
        out = copy.copy(self)
        out.images = images
        return out

    def subset(self, rows) -> ArraySource:
        """The samples at ``rows`` (sharing the image array)."""
        rows = np.asarray(rows, dtype=np.int64)
        out = ArraySource.__new__(ArraySource)
        out.images, out.image_index = self.images, self.image_index[rows]
        out.grasps, out.labels = self.grasps[rows], self.labels[rows]
        out.tags = SampleTags(self.tags.outcome[rows], self.tags.gm[rows])
        return out


class _ItemSource(Dataset):
    """Any indexable dataset of 3- or 4-tuples, with tags read once from its items."""

    def __init__(self, data) -> None:
        self.data = data
        outcome, gm = [], []
        for i in range(len(data)):
            item = data[i]
            if not isinstance(item, tuple | list) or len(item) not in (3, 4):
                raise DatasetError(
                    f"sample {i} is a {type(item).__name__}; expected (image, grasp, label[, meta])"
                )
            meta = item[3] if len(item) == 4 and isinstance(item[3], dict) else {}
            lab = int(item[2])
            outcome.append(meta.get("outcome", "success" if lab == 1 else "failure"))
            gm.append(meta.get("gm", "gm1"))
        self.tags = SampleTags(np.array(outcome, dtype=str), np.array(gm, dtype=str))

    def __len__(self) -> int:
        return len(self.data)

    def __getitem__(self, i: int):
        item = self.data[int(i)]
        return (
            item[0],
            item[1],
            item[2],
            {"outcome": str(self.tags.outcome[i]), "gm": str(self.tags.gm[i])},
        )


def as_source(data) -> Dataset:
    """A source with ``.tags``: ArraySource or objects with ``tags`` as they are, other
    sequences / map-style Datasets wrapped (reading each item once), iterables listed."""
    if hasattr(data, "tags") and hasattr(data, "__getitem__"):
        return data
    if not hasattr(data, "__getitem__") or not hasattr(data, "__len__"):
        data = list(data)
    return _ItemSource(data)
