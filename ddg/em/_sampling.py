"""The paper's class balancing and colliding-grasp handling, as a policy over sample tags.

Per gm group (EM training methodology and its footnotes):
- gm1: failures are under-sampled to the number of successes; 10 % of the training failures
  are drawn from grasps that collided with the table; colliding grasps stay in validation.
- gm2: colliding grasps are removed (training and validation); failures are over-sampled.
Training indices are redrawn every epoch from the policy's generator, so under-sampling sees
different failures each epoch.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field

import numpy as np

from ddg.em._sources import SampleTags
from ddg.errors import ConfigError, known

__all__ = ["BALANCE_MODES", "SamplingPolicy"]

#: "undersample" the majority class, "oversample" the minority class, or keep "none".
BALANCE_MODES = ("undersample", "oversample", "none")


def _paper_balance() -> dict[str, str]:
    return {"gm1": "undersample", "gm2": "oversample"}


def _paper_collided() -> dict[str, float]:
    return {"gm1": 0.1, "gm2": 0.0}


@dataclass(frozen=True)
class SamplingPolicy:
    """Which samples of each gm group train and validate, and how classes are balanced."""

    balance: str | Mapping[str, str] = field(default_factory=_paper_balance)
    """Balance mode per gm tag (groups not named: "none"), or one mode for all groups."""
    collided_fraction: Mapping[str, float] = field(default_factory=_paper_collided)
    """Share of a group's training failures drawn from table-colliding grasps (0 = removed)."""
    keep_collided_in_val: tuple[str, ...] = ("gm1",)
    """Groups whose colliding grasps stay in validation (others: removed)."""

    def __post_init__(self) -> None:
        modes = self.balance.values() if isinstance(self.balance, Mapping) else [self.balance]
        bad = set(modes) - set(BALANCE_MODES)
        if bad:
            raise ConfigError(
                f"unknown balance mode(s) {known(bad)}; known: {known(BALANCE_MODES)}"
            )
        for g, f in self.collided_fraction.items():
            if not 0.0 <= f < 1.0:
                raise ConfigError(f"collided_fraction[{g!r}] = {f} must be in [0, 1)")
        object.__setattr__(self, "keep_collided_in_val", tuple(self.keep_collided_in_val))

    def mode(self, gm: str) -> str:
        """The balance mode of group ``gm``."""
        if isinstance(self.balance, str):
            return self.balance
        return self.balance.get(gm, "none")

    def val_indices(self, tags: SampleTags) -> np.ndarray:
        """(K,) int64 sorted validation rows: all samples but the dropped colliding ones."""
        keep = (tags.outcome != "collided") | np.isin(tags.gm, self.keep_collided_in_val)
        return np.flatnonzero(keep)

    def train_indices(self, tags: SampleTags, rng: np.random.Generator) -> np.ndarray:
        """(K,) int64 training rows for one epoch, shuffled (repeats where over-sampled)."""
        # np.unique, not set(tolist()): no Python str per sample (2.4M of them at the paper's scale)
        parts = [self._group(tags, str(g), rng) for g in np.unique(tags.gm)]
        out = np.concatenate(parts) if parts else np.zeros(0, np.int64)
        return rng.permutation(out)

    def _group(self, tags: SampleTags, gm: str, rng: np.random.Generator) -> np.ndarray:
        g = tags.gm == gm
        succ = np.flatnonzero(g & (tags.outcome == "success"))
        fail = np.flatnonzero(g & (tags.outcome == "failure"))
        coll = np.flatnonzero(g & (tags.outcome == "collided"))
        f = float(self.collided_fraction.get(gm, 0.0))
        if f == 0.0 or len(coll) == 0:
            f, coll = 0.0, coll[:0]
        # Most failures drawable without repeats while keeping the collided share at f.
        f_max = min(int(np.floor(len(fail) / (1.0 - f) + 1e-9)), len(fail) + len(coll))
        mode = self.mode(gm)
        if not len(succ) or not f_max:
            mode = "none"  # one class is absent: nothing to balance against
        if mode == "undersample":
            n_s = n_f = min(len(succ), f_max)
        elif mode == "oversample":
            n_s = n_f = max(len(succ), f_max)
        else:
            n_s, n_f = len(succ), f_max
        return np.concatenate(
            [_draw(succ, n_s, rng), *_draw_failures(fail, coll, n_f, f, rng)]
        ).astype(np.int64)


def _draw(pool: np.ndarray, n: int, rng: np.random.Generator) -> np.ndarray:
    """n rows from pool: without repeats when n <= len(pool), else every row once plus repeats."""
    if n == 0 or not len(pool):
        return pool[:0]
    if n <= len(pool):
        return rng.choice(pool, n, replace=False) if n < len(pool) else pool.copy()
    return np.concatenate([pool, rng.choice(pool, n - len(pool), replace=True)])


def _draw_failures(fail, coll, n, f, rng) -> tuple[np.ndarray, np.ndarray]:
    n_c = int(round(f * n)) if len(coll) else 0
    if n <= len(fail) + len(coll):  # no repeats needed: stay within both pools
        n_c = min(max(n_c, n - len(fail)), len(coll))
    return _draw(coll, n_c, rng), _draw(fail, n - n_c, rng)
