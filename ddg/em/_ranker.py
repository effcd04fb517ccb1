"""EMRanker: image features computed once per view, grasps scored in batches over them."""

from __future__ import annotations

import hashlib
import threading
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import torch

from ddg.em._config import EMConfig
from ddg.em._inputs import grasp_vector, image_tensor
from ddg.em._models import EvaluativeModel
from ddg.errors import ConfigError

__all__ = ["EMRanker", "ViewFeatures"]


@dataclass(frozen=True)
class ViewFeatures:
    """The cached image-side output of an EM for one view (EM1: (1, 1024) after the image FC;
    EM2: (1, 1024, 14, 14) stage-3 map; EM3: (1, 512) GAP vector; widths at paper preset)."""

    tensor: torch.Tensor
    key: str


class EMRanker:
    """Scores many grasps on one view with one image pass (the model is put in eval mode).

    ``view_input = "image"``: a view is its EM image (EM-G's ranker reads a cloud instead).

    Safe to share between threads: the one-view feature cache is guarded by a lock.

    Args:
        model: a trained EM.
        config: its config (default ``model.config``).
        batch_size: grasps per head evaluation.
        device: where to run (default the model's).
    """

    view_input = "image"

    def __init__(
        self,
        model: EvaluativeModel,
        config: EMConfig | None = None,
        batch_size: int = 500,
        device: str | torch.device | None = None,
    ) -> None:
        if batch_size < 1:
            raise ConfigError(f"batch_size must be >= 1; got {batch_size}")
        self.config = config or model.config
        self.device = (
            torch.device(device) if device is not None else next(model.parameters()).device
        )
        self.model = model.to(self.device).eval()
        self.batch_size = batch_size
        self._cache: ViewFeatures | None = None
        self._lock = threading.Lock()

    def clear_cache(self) -> None:
        """Forget the cached view features."""
        with self._lock:
            self._cache = None

    @torch.no_grad()
    def image_features(self, image) -> ViewFeatures | list[ViewFeatures]:
        """Features of an EM image (224, 224, 3) / (3, 224, 224) → one ViewFeatures; a batch
        (B, ...) → a list. The last single view is cached by content."""
        x = image_tensor(image)
        if x.shape[0] > 1:
            f = self.model.image_features(x.to(self.device))
            return [ViewFeatures(f[i : i + 1], "") for i in range(len(f))]
        key = hashlib.sha1(x.numpy().tobytes()).hexdigest()
        with self._lock:  # threads sharing a ranker (viewer pages) must not swap its cache
            if self._cache is None or self._cache.key != key:
                self._cache = ViewFeatures(self.model.image_features(x.to(self.device)), key)
            return self._cache

    def _features(self, view) -> torch.Tensor:
        return (view if isinstance(view, ViewFeatures) else self.image_features(view)).tensor

    def _grasps(self, grasps, grasp_types) -> torch.Tensor:
        g = grasps.detach().cpu().numpy() if torch.is_tensor(grasps) else np.asarray(grasps)
        c = self.config
        if g.ndim == 3:
            if grasp_types is None:
                raise ConfigError("grasps given as (M, W, 7+D) waypoints need grasp_types (M,)")
            if g.shape[1:] != (c.n_waypoints, c.waypoint_dim):
                raise ConfigError(
                    f"grasps have shape {g.shape}; expected (M, {c.n_waypoints}, {c.waypoint_dim})"
                )
            g = grasp_vector(g, grasp_types, c.n_types)
        if g.ndim != 2 or g.shape[1] != c.grasp_dim:
            raise ConfigError(
                f"grasps have shape {g.shape}; expected (M, {c.grasp_dim}) grasp vectors or "
                f"(M, {c.n_waypoints}, {c.waypoint_dim}) camera-frame waypoints + types"
            )
        return torch.as_tensor(g, dtype=torch.float32)

    @torch.no_grad()
    def score(self, view, grasps, grasp_types=None) -> np.ndarray:
        """(M,) float32 success probabilities of grasps on one view.

        Args:
            view: an EM image (224, 224, 3) or the ViewFeatures of one.
            grasps: (M, 280) grasp vectors, or (M, 10, 27) camera-frame waypoints with
                ``grasp_types`` (M,) int / (M, 10) one-hot.
        """
        f = self._features(view)
        g = self._grasps(grasps, grasp_types)
        out = []
        for s in range(0, len(g), self.batch_size):
            logits = self.model.head(f, g[s : s + self.batch_size].to(self.device))
            out.append(torch.softmax(logits, -1)[:, 1].cpu())
        return torch.cat(out).numpy() if out else np.zeros(0, np.float32)

    def rank(self, view, grasps, grasp_types=None) -> tuple[np.ndarray, np.ndarray]:
        """Indices of grasps sorted by descending score, and the (M,) scores."""
        s = self.score(view, grasps, grasp_types)
        return np.argsort(-s, kind="stable"), s

    def objective(self, view) -> Callable[[torch.Tensor], torch.Tensor]:
        """A differentiable f(grasp vectors (M, G) float32) → (M,) success probability on one
        view, for gradient ascent (gradients flow through the input normalisation)."""
        f = self._features(view)

        def fn(g: torch.Tensor) -> torch.Tensor:
            return torch.softmax(self.model.head(f, g.to(self.device)), -1)[:, 1]

        return fn
