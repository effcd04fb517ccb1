"""Parameters of GM1 (Kopicki et al. IJRR 2015), with the source of every default."""

from __future__ import annotations

import dataclasses

from ddg.errors import ConfigError

__all__ = ["GM1Params"]


@dataclasses.dataclass(frozen=True)
class GM1Params:
    """Learning, transfer and generation parameters of GM1. Units: metres, radians.

    "GM1" marks a value from the original implementation (as given in the brief); "ours" marks a
    value chosen here, with the reason in its doc line.
    """

    # Object model (eq. 1-2).
    feature_radius: float = 0.015
    """Curvature neighbourhood radius, m (GM1: 0.015)."""
    feature_voxel: float = 0.003
    """One feature per cube of this edge, m (ours: ~1 feature per 9 mm², 17 ms per view)."""
    sigma_p: float = 0.005
    """Position bandwidth of every pose kernel, m (GM1: 0.005)."""
    kappa_q: float = 200.0
    """Orientation concentration of every pose kernel, dimensionless (GM1: 200)."""
    sigma_r: float = 15.0
    """Curvature bandwidth, 1/m (ours: half the 10-90 % spread of k1 on a simulated can view)."""
    min_cloud_points: int = 250
    """Fewer points in a cloud is a SensingError (the capture's minimum object points, 250)."""

    # Contact models (eq. 3-4).
    delta: float = 0.01
    """Contact distance δ: features farther from a link get weight 0, m (GM1: 0.01)."""
    lambda_: float = 50.0
    """Weight fall-off λ of exp(−λ‖p − a‖²), 1/m² (GM1: 50; ~flat within δ in metres)."""
    min_contact_points: int = 50
    """A link with fewer features within δ gets no contact model (GM1: 50; we drop, not pad)."""
    umbilic_threshold: float = 15.0
    """|k1 − k2| below this (1/m): principal directions undefined, transfer spins the frame
    uniformly about the normal; above: only the sign ambiguity, a 0 or π turn (ours: σ_r)."""

    # Hand-configuration model (eq. 5-6).
    alpha: float = 1.0
    """Weight fall-off α of exp(−α‖h(γ) − h^g‖²), 1/rad² (ours: e^−1 about 1 rad from h^g)."""
    beta: float = 0.5
    """γ runs over [−β, β]: half-way to the pre-grasp and as far beyond the grasp (ours)."""
    n_gamma: int = 21
    """Grid points of γ (ours: steps of 0.05 for β = 0.5)."""
    sigma_hc: float = 0.1
    """Per-joint bandwidth of the configuration kernels, rad (ours: ~6°)."""
    couple_joints: bool = True
    """Apply the hand's joint coupling (TIP follows OUT) to sampled and perturbed configs."""

    # Query density (eq. 7).
    n_query_kernels: int = 5000
    """Kernels K_Q per query density (GM1: 5000)."""
    min_relative_weight: float = 1e-3
    """Transfer drops kernels lighter than this × the heaviest (ours; see _query.py)."""
    query_neighbors: int = 32
    """At most this many nearest kernels summed per evaluation (ours: ≥ 99 % of the mass on a
    can; see _query.py)."""
    query_cutoff: float = 3.0
    """Kernels farther than this in kernel units (Mahalanobis) are left out (ours: e^−4.5)."""
    query_tail_eps: float = 0.5
    """The search finds a pose's tail kernels (none within the cutoff) by an approximate
    search, each within (1 + this) × the exact distance; 0: exact (ours: halves the search's
    time; kept grasps are re-scored exactly)."""

    # Generation (eq. 8).
    n_candidates: int = 200
    """Initial candidates per grasp model (ours: 2× the paper's 100, pruned to the best)."""
    n_steps: int = 50
    """Hill-climbing steps (ours: 50 keeps 10 models × 10 grasps near 5 s on one core)."""
    prune_at: tuple[float, ...] = (0.1, 0.5)
    """Fractions of the steps after which candidates are pruned (GM1: after the first tenth)."""
    prune_keep: tuple[float, ...] = (0.25, 0.4)
    """Fraction kept at each pruning (ours: 200 → 50 → 20, still 2× the kept 10)."""
    step_position: float = 0.01
    """Initial wrist position step (std), m (ours: 2σ_p; shrinks by step_decay)."""
    step_rotation: float = 0.1
    """Initial wrist rotation step (std of the angle), rad (ours: ~1.5 cm at the fingertips)."""
    step_joints: float = 0.1
    """Initial joint step (std), rad (ours: σ_hc)."""
    step_decay: float = 0.1
    """Final step size as a fraction of the initial one (ours)."""

    # Penetration expert.
    sigma_penetration: float = 0.005
    """Depth scale of the penalty −Σ (depth/σ)², m (ours: σ_p, comparable to one link's log Q)."""
    table_z: float = 0.005
    """Hand points below this height are penetrating the table, m (the brief: 0.005)."""
    max_depth: float = 0.02
    """Depth behind the observed surface beyond which it is unknown (not penalised), m (ours)."""
    grid_voxel: float = 0.004
    """Edge of the penetration look-up grid's cells, m (ours: < σ_penetration)."""
    points_per_link: int = 12
    """Collision points per finger link (ours: ~1 per 5 mm on a 5.5 cm phalanx)."""
    points_palm: int = 32
    """Collision points on the palm link (ours)."""
    approach_table: bool = True
    """Also penalise the table at the approach's first waypoint: the pregrasp configuration,
    backed off ``approach_distance`` along the palm normal (ours: on 8 test scenes, grasps
    that hit the table on the approach fell from 30 % to 19 %)."""

    approach_path_checks: int = 12
    """Poses along each surviving grasp's whole approach (the straight path of
    ``GM1.trajectories`` from its first waypoint to the grasp, joints moving from h^t to h^g)
    at which the hand points are checked against ``table_z`` after the search: the worst pose's
    table term replaces the first waypoint's in the energy, and among a grasp model's survivors
    those whose path stays clear are kept first, the others only to fill ``per_type`` (ours: the
    approach expert of ``approach_table`` checks the whole path; 0 or 1: the first waypoint
    only). Needs ``approach_table``."""

    drop_table_contacts: bool = True
    """Leave out of the proposals every grasp whose hand points go below ``table_z`` anywhere
    on its approach path (the ``approach_path_checks`` poses, the grasp included): the table's
    plane is known, so such a grasp is not proposed (ours, chosen on val: on 2,000 simulated GM1
    candidates of 20 val cases the check flagged 317, all 238 table collisions among them, and
    32 of the 446 successes)."""

    # Trajectory.
    approach_distance: float = 0.1
    """Wrist back-off along −palm normal at the first waypoint, m (the brief: 0.1)."""
    n_waypoints: int = 10
    """Waypoints per trajectory (paper: 10)."""

    def __post_init__(self) -> None:
        positive = (
            "feature_radius", "feature_voxel", "sigma_p", "kappa_q", "sigma_r", "delta",
            "lambda_", "min_relative_weight", "alpha", "beta", "sigma_hc", "query_cutoff",
            "step_position", "step_rotation", "step_joints", "step_decay", "sigma_penetration",
            "max_depth", "grid_voxel", "approach_distance",
        )  # fmt: skip
        for f in positive:
            v = getattr(self, f)
            if not (isinstance(v, int | float) and v > 0):
                raise ConfigError(f"GM1Params.{f} must be > 0; got {v!r}")
        counts = (
            "min_cloud_points", "min_contact_points", "n_gamma", "n_query_kernels",
            "query_neighbors", "n_candidates", "n_steps", "points_per_link", "points_palm",
            "n_waypoints",
        )  # fmt: skip
        for f in counts:
            v = getattr(self, f)
            if not (isinstance(v, int) and v >= 1):
                raise ConfigError(f"GM1Params.{f} must be an int >= 1; got {v!r}")
        checks = self.approach_path_checks
        if not (isinstance(checks, int) and not isinstance(checks, bool) and checks >= 0):
            raise ConfigError(f"GM1Params.approach_path_checks must be an int >= 0; got {checks!r}")
        if not (isinstance(self.query_tail_eps, int | float) and self.query_tail_eps >= 0):
            raise ConfigError(f"GM1Params.query_tail_eps must be >= 0; got {self.query_tail_eps!r}")
        if self.n_gamma < 2:
            raise ConfigError(f"GM1Params.n_gamma must be >= 2; got {self.n_gamma}")
        if len(self.prune_at) != len(self.prune_keep):
            raise ConfigError(
                f"GM1Params.prune_at and prune_keep must have the same length; got "
                f"{len(self.prune_at)} and {len(self.prune_keep)}"
            )
        if not all(0 < a < 1 for a in self.prune_at) or list(self.prune_at) != sorted(
            self.prune_at
        ):
            raise ConfigError(f"GM1Params.prune_at must rise within (0, 1); got {self.prune_at}")
        if not all(0 < k <= 1 for k in self.prune_keep):
            raise ConfigError(f"GM1Params.prune_keep must lie in (0, 1]; got {self.prune_keep}")
        if self.step_decay > 1:
            raise ConfigError(f"GM1Params.step_decay must be in (0, 1]; got {self.step_decay}")

    def to_dict(self) -> dict:
        """JSON-ready field values."""
        d = dataclasses.asdict(self)
        d["prune_at"], d["prune_keep"] = list(self.prune_at), list(self.prune_keep)
        return d

    @classmethod
    def from_dict(cls, d: dict) -> GM1Params:
        """Inverse of :meth:`to_dict`; unknown keys are a ConfigError."""
        names = {f.name for f in dataclasses.fields(cls)}
        if unknown := set(d) - names:
            raise ConfigError(f"unknown GM1Params fields {sorted(unknown)}; known: {sorted(names)}")
        d = dict(d)
        for k in ("prune_at", "prune_keep"):
            if k in d:
                d[k] = tuple(d[k])
        return cls(**d)
