"""Trial settings and the vocabulary of outcomes, failure causes and phases."""

from __future__ import annotations

import dataclasses

from ddg.errors import ConfigError, known

__all__ = [
    "CAUSES",
    "OUTCOMES",
    "PHASES",
    "Cause",
    "Outcome",
    "Phase",
    "TrialConfig",
]


class Outcome:
    """Outcome of a trial (strings, so they store and print as they read)."""

    SUCCESS = "success"
    FAILURE = "failure"
    COLLIDED = "collided"


class Cause:
    """Why a trial did not succeed (``None`` for a success)."""

    COLLIDED_TABLE = "collided_table"
    NO_CONTACT = "no_contact"
    OBJECT_PUSHED = "object_pushed"
    DROPPED_IN_LIFT = "dropped_in_lift"
    DROPPED_IN_HOLD = "dropped_in_hold"
    SIM_UNSTABLE = "sim_unstable"


class Phase:
    """Phase index stored per recorded frame."""

    APPROACH = 0
    CLOSE = 1
    LIFT = 2
    HOLD = 3


OUTCOMES = (Outcome.SUCCESS, Outcome.FAILURE, Outcome.COLLIDED)
CAUSES = (
    Cause.COLLIDED_TABLE,
    Cause.NO_CONTACT,
    Cause.OBJECT_PUSHED,
    Cause.DROPPED_IN_LIFT,
    Cause.DROPPED_IN_HOLD,
    Cause.SIM_UNSTABLE,
)
PHASES = ("approach", "close", "lift", "hold")
JACOBIANS = ("sparse", "dense", "auto")


def _positive(name: str, value: float) -> None:
    if not value > 0:
        raise ConfigError(f"TrialConfig.{name} must be > 0; got {value!r}")


def _non_negative(name: str, value: float) -> None:
    if not value >= 0:
        raise ConfigError(f"TrialConfig.{name} must be >= 0; got {value!r}")


@dataclasses.dataclass(frozen=True)
class TrialConfig:
    """Settings of one grasp trial; defaults are the paper's / original simulator's where known.

    Durations are simulated seconds. Phases: approach along the waypoints, close, lift, hold.
    """

    timestep: float = 0.002
    """Physics step, s (original simulator: 0.002)."""
    jacobian: str = "sparse"
    """MuJoCo's constraint Jacobian: "sparse" (ours, measured faster at the same outcomes),
    "dense" or "auto" (MuJoCo's default, dense below 60 dofs; the settings before #16)."""
    support_hull: bool = True
    """The object rests on the table through its convex hull against a plane (up to 4
    contacts) instead of through each convex part against the table box (False: the settings
    before; see ``ddg.sim._assembly._add_support_hull``). The model is built, and cached, per
    value. Measured on the 482-grasp GM1 reference set: 1.09-1.10x trials per core-second,
    outcome agreement 98.3 % (``benchmarks/sim_settings.py``)."""
    approach_speed: float = 0.4
    """Wrist speed along the approach path, m/s (ours; rotation counts 0.1 m per rad)."""
    approach_min_duration: float = 0.25
    """Shortest approach, s (a path of a few mm still gets time to settle the weld)."""
    approach_max_duration: float = 1.0
    """Longest approach, s (long paths move faster, keeping trials short)."""
    rotation_length: float = 0.1
    """Path length charged per radian of wrist rotation when timing the approach, m/rad."""
    close_duration: float = 0.5
    """Longest closing phase, s (ours); it ends earlier once the fingers have settled, which is
    rare: on 120 GM1 reference grasps it lasted 0.499 s on average, the fingers still moving at
    0.1-0.3 rad/s, and allowing up to 1.5 s changed no top grasp's outcome on 100 val cases
    (``scripts/trial_details.py``)."""
    close_ramp: float = 0.2
    """Time over which the joint targets ramp from the final waypoint to the closed targets, s."""
    settle_speed: float = 0.05
    """Finger joint speed below which the fingers count as settled, rad/s."""
    lift_height: float = 1.0
    """Lift height above the grasp pose, m (paper: "lifted one metre above the table")."""
    lift_duration: float = 1.2
    """Lift time with a minimum-jerk profile, s (ours; peak accel. 5.8·h/T² ≈ 4 m/s² at 1.2 s)."""
    hold_duration: float = 2.0
    """Hold time at the top, s (original simulator: 2 s)."""
    hold_rest_exit: bool = True
    """End the hold early once its outcome is settled: the hand and the object at rest (below
    ``rest_speed`` / ``rest_angular_speed``, fingers below ``settle_speed``) for ``rest_window``
    after at least ``hold_min_duration``. The inputs are constant during the hold, so a grasp at
    rest stays at rest; the fidelity check (``benchmarks/bench_sim.py --fidelity``) measures the
    outcome agreement with the full 2 s. False: always hold the full ``hold_duration``."""
    hold_min_duration: float = 0.5
    """Shortest hold before the rest exit may end it, s (ours)."""
    rest_window: float = 0.3
    """How long everything must stay at rest to end the hold, s (ours)."""
    rest_speed: float = 0.005
    """Object and wrist speed counted as at rest, m/s (ours: 7.5 mm over the longest remaining
    1.5 s, against the 10 cm ``drop_distance``)."""
    rest_angular_speed: float = 0.05
    """Object and wrist angular speed counted as at rest, rad/s (ours)."""
    control_every: int = 5
    """Physics steps between updates of the mocap pose and joint targets (100 Hz at 0.002 s)."""
    record_every: int = 3
    """Control ticks between recorded frames (33 Hz with the defaults)."""
    precheck_spacing: float = 0.005
    """Largest wrist translation between collision-precheck poses, m."""
    precheck_angle: float = 0.05
    """Largest wrist rotation between collision-precheck poses, rad."""
    precheck_joint_step: float = 0.05
    """Largest joint change between collision-precheck poses, rad."""
    push_threshold: float = 0.02
    """Object translation before closure above which a failure is blamed on pushing, m."""
    push_angle: float = 0.35
    """Object rotation before closure above which a failure is blamed on pushing, rad."""
    drop_distance: float = 0.1
    """Object translation relative to the wrist (since closing) that counts as dropped, m."""
    lifted_fraction: float = 0.5
    """Success needs the object raised by at least this fraction of ``lift_height``."""
    max_speed: float = 50.0
    """Any body speed above this is a blow-up, m/s or rad/s (reported as ``sim_unstable``)."""
    relax_wrist: bool = False
    """Before closing, move the wrist's target to where the wrist actually is, so a hand the
    object or the table blocked on its approach stops pushing through the weld (ours, not the
    paper's; off by default: measured on val by ``scripts/trial_details.py``, not adopted)."""
    open_at_hold: bool = False
    """Test hook: open the hand when the hold starts (the grasp must then drop the object)."""
    record: bool = True
    """Keep a :class:`TrialRecording` of the trial (hand, object, contacts, ~33 Hz)."""

    def __post_init__(self) -> None:
        for name in (
            "timestep",
            "approach_speed",
            "approach_max_duration",
            "rotation_length",
            "close_duration",
            "settle_speed",
            "lift_height",
            "lift_duration",
            "precheck_spacing",
            "precheck_angle",
            "precheck_joint_step",
            "push_threshold",
            "push_angle",
            "drop_distance",
            "max_speed",
            "rest_window",
            "rest_speed",
            "rest_angular_speed",
        ):
            _positive(name, getattr(self, name))
        for name in ("approach_min_duration", "close_ramp", "hold_duration", "hold_min_duration"):
            _non_negative(name, getattr(self, name))
        if self.approach_min_duration > self.approach_max_duration:
            raise ConfigError(
                "TrialConfig.approach_min_duration must be <= approach_max_duration; got "
                f"{self.approach_min_duration} > {self.approach_max_duration}"
            )
        if self.close_ramp > self.close_duration:
            raise ConfigError(
                f"TrialConfig.close_ramp must be <= close_duration; got {self.close_ramp} > "
                f"{self.close_duration}"
            )
        if self.jacobian not in JACOBIANS:
            raise ConfigError(
                f"TrialConfig.jacobian must be one of {known(JACOBIANS)}; got {self.jacobian!r}"
            )
        if not 0 < self.lifted_fraction <= 1:
            raise ConfigError(
                f"TrialConfig.lifted_fraction must be in (0, 1]; got {self.lifted_fraction}"
            )
        for name in ("control_every", "record_every"):
            v = getattr(self, name)
            if not isinstance(v, int) or isinstance(v, bool) or v < 1:
                raise ConfigError(f"TrialConfig.{name} must be an integer >= 1; got {v!r}")

    @property
    def control_dt(self) -> float:
        """Seconds between control updates."""
        return self.timestep * self.control_every

    def replace(self, **changes) -> TrialConfig:
        """A copy with some fields changed (validated again)."""
        names = {f.name for f in dataclasses.fields(self)}
        bad = set(changes) - names
        if bad:
            raise ConfigError(f"unknown TrialConfig fields {sorted(bad)}; known: {known(names)}")
        return dataclasses.replace(self, **changes)
