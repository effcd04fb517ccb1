"""A tiny synthetic EM data set: blob images and grasps whose label depends on both."""

from __future__ import annotations

import numpy as np

from ddg.em._inputs import grasp_vector
from ddg.em._sources import ArraySource
from ddg.geometry import as_generator, random_quaternions

__all__ = ["synthetic_source"]


def synthetic_source(
    n_views: int = 8,
    grasps_per_view: int = 16,
    seed: int | np.random.Generator | None = 0,
    image_size: int = 224,
    waypoint_dim: int = 27,
    collided_fraction: float = 0.2,
    gm: str | None = None,
) -> ArraySource:
    """Views of one Gaussian blob of brightness ``a`` in [0, 1]; a grasp succeeds when
    ``(a - 0.5) · (x_final - 0)`` > 0 (x of its final waypoint, m). A share
    ``collided_fraction`` of failures is tagged "collided"; gm tags alternate gm1/gm2 by view
    unless ``gm`` is given. Deterministic for a seed."""
    rng = as_generator(seed)
    n = n_views * grasps_per_view
    yy, xx = np.mgrid[0:image_size, 0:image_size] / image_size
    a = rng.uniform(0.0, 1.0, n_views)
    c = rng.uniform(0.3, 0.7, (n_views, 2))
    blob = np.exp(-((xx - c[:, None, None, 0]) ** 2 + (yy - c[:, None, None, 1]) ** 2) / 0.02)
    images = (a[:, None, None, None] * blob[..., None] * np.array([1.0, 0.6, 0.3])).astype(
        np.float32
    )
    images += rng.normal(0, 0.01, images.shape).astype(np.float32)
    w = np.zeros((n, 10, waypoint_dim))
    start = rng.normal(0, 0.05, (n, 3)) + [0.0, 0.0, 0.5]
    end = start + rng.normal(0, 0.05, (n, 3))
    t = np.linspace(0, 1, 10)[None, :, None]
    w[:, :, :3] = start[:, None] + t * (end - start)[:, None]
    w[:, :, 3:7] = random_quaternions(rng, n)[:, None]
    w[:, :, 7:] = t * rng.uniform(0.1, 1.2, (n, 1, waypoint_dim - 7))
    types = rng.integers(0, 10, n)
    view = np.repeat(np.arange(n_views), grasps_per_view)
    success = (a[view] - 0.5) * w[:, -1, 0] > 0
    outcome = np.where(success, "success", "failure").astype("<U8")
    fail = np.flatnonzero(~success)
    coll = fail[rng.random(len(fail)) < collided_fraction]
    outcome[coll] = "collided"
    tags = np.full(n, gm) if gm else np.where(view % 2 == 0, "gm1", "gm2")
    return ArraySource(images, view, grasp_vector(w, types), outcome, tags)
