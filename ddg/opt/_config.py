"""Parameters of the EM-driven grasp tuners, with the paper's values as defaults."""

from __future__ import annotations

from dataclasses import dataclass

from ddg.errors import ConfigError, known

__all__ = ["GA_METHODS", "METHODS", "SA_METHODS", "GAConfig", "SAConfig"]

#: GA1 positions, GA2 joints, GA3 both.
GA_METHODS = ("ga1", "ga2", "ga3")
#: SA1 positions, SA2 final-joint scale, SA3 both.
SA_METHODS = ("sa1", "sa2", "sa3")
METHODS = GA_METHODS + SA_METHODS


@dataclass(frozen=True)
class GAConfig:
    """Gradient ascent on the EM's success probability (V12-V14)."""

    method: str = "ga3"
    """"ga1" (shift all waypoint positions by the mean position gradient), "ga2" (every joint
    at every waypoint on its own gradient) or "ga3" (both)."""
    iterations: int = 50
    """Gradient steps (the paper's 50)."""
    lr_position: float = 0.001
    """Step size for positions, m per unit of probability gradient (the paper's 0.001)."""
    lr_joint: float = 0.01
    """Step size for joint angles, rad per unit of probability gradient (the paper's 0.01)."""

    def __post_init__(self) -> None:
        if self.method not in GA_METHODS:
            raise ConfigError(f"unknown GA method {self.method!r}; known: {known(GA_METHODS)}")
        if self.iterations < 0 or self.lr_position < 0 or self.lr_joint < 0:
            raise ConfigError(
                f"iterations {self.iterations}, lr_position {self.lr_position} and lr_joint "
                f"{self.lr_joint} must be >= 0"
            )


@dataclass(frozen=True)
class SAConfig:
    """Simulated annealing on the EM's success probability (V15-V17)."""

    method: str = "sa3"
    """"sa1" (shift all positions by one Gaussian 3-vector), "sa2" (scale the final joints by
    one Gaussian factor, interpolate the rest) or "sa3" (both)."""
    iterations: int = 5
    """Annealing iterations (the paper's 5)."""
    perturbations: int = 20
    """Random perturbations of the current grasp scored per iteration (the paper's 20)."""
    temperature: float = 0.2
    """Initial temperature, in units of success probability (the paper's 0.2)."""
    cooling: float = 0.5
    """Temperature factor after every iteration (the paper halves it)."""
    patience: int = 3
    """Stop after this many iterations without a better best score (the paper's 3)."""
    sigma_position: float = 0.001
    """Standard deviation of the position shift per axis, m (the paper's 0.001)."""
    sigma_scale: float = 0.001
    """Standard deviation of the joint scale factor around 1 (the paper's 0.001)."""

    def __post_init__(self) -> None:
        if self.method not in SA_METHODS:
            raise ConfigError(f"unknown SA method {self.method!r}; known: {known(SA_METHODS)}")
        if self.iterations < 0 or self.perturbations < 1 or self.patience < 1:
            raise ConfigError(
                f"iterations {self.iterations} (>= 0), perturbations {self.perturbations} and "
                f"patience {self.patience} (>= 1) are out of range"
            )
        if self.temperature <= 0 or not 0 < self.cooling <= 1:
            raise ConfigError(
                f"temperature {self.temperature} must be > 0 and cooling {self.cooling} in (0, 1]"
            )
        if self.sigma_position < 0 or self.sigma_scale < 0:
            raise ConfigError("sigma_position and sigma_scale must be >= 0")
