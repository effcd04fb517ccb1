"""Hand-configuration model (paper eq. 5-6): a KDE along the demonstrated closing path."""

from __future__ import annotations

import dataclasses

import numpy as np
from scipy.special import logsumexp

from ddg.errors import HandError
from ddg.geometry import as_generator, gaussian_logpdf
from ddg.gm._params import GM1Params

__all__ = ["ConfigModel"]


@dataclasses.dataclass(frozen=True, eq=False)
class ConfigModel:
    """C(h) = Σ_γ w(γ) N_D(h | h(γ), σ_hc), h(γ) = (1 − γ) h^g + γ h^t, γ on a grid in [−β, β],
    w(γ) ∝ exp(−α‖h(γ) − h^g‖²), normalised to sum 1. Joint angles in rad.

    Attributes:
        grasp: (D,) h^g, the demonstrated grasp configuration.
        pregrasp: (D,) h^t, the configuration where closing began.
        lower, upper: (D,) joint limits; kernel centres are clipped to them.
        alpha, beta, sigma, n_gamma: the model's parameters (see :class:`GM1Params`).
    """

    grasp: np.ndarray
    pregrasp: np.ndarray
    lower: np.ndarray
    upper: np.ndarray
    alpha: float
    beta: float
    sigma: float
    n_gamma: int

    def __post_init__(self) -> None:
        d = len(self.grasp)
        for name in ("pregrasp", "lower", "upper"):
            if np.shape(getattr(self, name)) != (d,):
                raise HandError(
                    f"config model: {name} must be ({d},) like grasp; "
                    f"got {np.shape(getattr(self, name))}"
                )

    @classmethod
    def learn(cls, grasp, pregrasp, lower, upper, params: GM1Params | None = None) -> ConfigModel:
        """Model of one demonstration's closing path from h^t (pregrasp) to h^g (grasp)."""
        params = params or GM1Params()
        f = lambda a: np.asarray(a, dtype=np.float64).copy()  # noqa: E731
        return cls(
            f(grasp), f(pregrasp), f(lower), f(upper),
            float(params.alpha), float(params.beta), float(params.sigma_hc), int(params.n_gamma),
        )  # fmt: skip

    @property
    def dim(self) -> int:
        return len(self.grasp)

    @property
    def gammas(self) -> np.ndarray:
        """(G,) the γ grid."""
        return np.linspace(-self.beta, self.beta, self.n_gamma)

    @property
    def centres(self) -> np.ndarray:
        """(G, D) kernel centres h(γ), clipped to the joint limits."""
        g = self.gammas[:, None]
        return np.clip((1.0 - g) * self.grasp + g * self.pregrasp, self.lower, self.upper)

    @property
    def log_weights(self) -> np.ndarray:
        """(G,) normalised log w(γ)."""
        lw = -self.alpha * np.sum((self.centres - self.grasp) ** 2, axis=1)
        return lw - logsumexp(lw)

    def logpdf(self, h) -> np.ndarray:
        """Log C(h) for (..., D) configurations, rad → (...,) float64 (density w.r.t. rad^D)."""
        h = np.asarray(h, dtype=np.float64)
        if h.ndim == 0 or h.shape[-1] != self.dim:
            raise HandError(f"configurations must be (..., {self.dim}) rad; got {h.shape}")
        logk = gaussian_logpdf(h[..., None, :], self.centres, self.sigma)
        return logsumexp(logk + self.log_weights, axis=-1)

    def sample(self, rng, n: int) -> np.ndarray:
        """(n, D) float64 draws from C, clipped to the joint limits; ``rng`` a Generator or seed."""
        g = as_generator(rng)
        k = g.choice(self.n_gamma, size=int(n), p=np.exp(self.log_weights))
        h = self.centres[k] + self.sigma * g.standard_normal((int(n), self.dim))
        return np.clip(h, self.lower, self.upper)

    def mode(self) -> np.ndarray:
        """(D,) the centre of highest weight (h^g)."""
        return self.centres[int(np.argmax(self.log_weights))]

    def to_arrays(self) -> dict[str, np.ndarray]:
        return {
            "grasp": self.grasp, "pregrasp": self.pregrasp, "lower": self.lower,
            "upper": self.upper,
            "scalars": np.array([self.alpha, self.beta, self.sigma, self.n_gamma], dtype=float),
        }  # fmt: skip

    @classmethod
    def from_arrays(cls, a: dict[str, np.ndarray]) -> ConfigModel:
        s = np.asarray(a["scalars"], dtype=float)
        return cls(
            np.asarray(a["grasp"], float), np.asarray(a["pregrasp"], float),
            np.asarray(a["lower"], float), np.asarray(a["upper"], float),
            float(s[0]), float(s[1]), float(s[2]), int(s[3]),
        )  # fmt: skip
