"""Parameters of GM2 (Kopicki et al. IJRR 2019, as this paper's "Improved Generative Learning"
section summarises it) beyond GM1's, with the source of every default."""

from __future__ import annotations

import dataclasses

from ddg.errors import ConfigError

__all__ = ["GM2Params"]


@dataclasses.dataclass(frozen=True)
class GM2Params:
    """What GM2 adds to :class:`ddg.gm.GM1Params` (which it uses for everything else)."""

    view_min_contact_points: int = 20
    """A link needs this many features within δ in one view to get a contact model there (ours:
    one view sees a third to a sixth of the features GM1's six-view cloud has; GM1: 50)."""
    view_min_contacts: int = 2
    """A view gives a grasp model only with this many contact models (ours: one contact alone
    leaves the wrist free to spin about it); a demonstration with no such view keeps its view
    with the most contact models."""
    sketch_kernels: int = 32
    """Kernels per contact model in the divergence's Monte Carlo sketch (ours: the divergence's
    standard error ~1/√32 of its spread; clustering 60 models per link takes ~0.1 s)."""
    transfer_sketch_kernels: int = 4
    """Sketch size when the divergence weights query kernels at transfer (ours; was 8: chosen
    with ``query_kernels`` and ``survivors_per_grasp`` on 100 val cases, see the last one)."""
    query_kernels: int = 1500
    """Kernels K_Q per query density (GM1: 5000; ours: the divergence weighting concentrates
    the mass, and GM2 has a density per prototype; was 2500, see ``survivors_per_grasp``)."""
    sigma_normal: float = 0.3
    """Normal-angle bandwidth of the kernel distance, rad (ours: ~17°, about the spread of the
    simulated views' normals at a 15 mm feature radius)."""
    cutoff: float = 3.0
    """Truncation c of the kernel distance (ours: GM1's query cutoff, 3 bandwidths)."""
    preference: float | None = None
    """Affinity propagation's preference; None: the median similarity (Frey & Dueck's default)."""
    transfer_weight: float = 1.0
    """Query kernel log-weight adds −½ · this · D(M‖O | T): 1 is the KL reading (ours)."""
    evaluation_weight: float = 1.0
    """A candidate's energy adds −½ · this · Σ_links D(M_i‖O | T_i) (ours: the KL reading)."""
    candidates_per_type: int = 240
    """Initial candidates per grasp type, shared by its view models (ours: GM1's 200 per
    demonstration and a fifth more; the search's cost then stays near GM1's)."""
    survivors_per_grasp: float = 1.0
    """Search survivors per kept grasp, re-scored with the divergence before the cut (ours).

    Was 2.0, with ``transfer_sketch_kernels`` 8 and ``query_kernels`` 2500: a full proposal
    then took 7.4 s on one core, against the 5 s asked. The three were chosen together on 100
    val cases (``scripts/gm2_budget.py``; rule fixed before the run: the fastest setting whose
    top-grasp successes are at least the old ones' minus 2): old 62/100 at 7.4 CPU-s,
    survivors 1 + sketch 4 57/100 at 4.8 s, these 69/100 at 4.1 s (McNemar p = 0.23 against
    the old)."""

    def __post_init__(self) -> None:
        for f in ("view_min_contact_points", "view_min_contacts", "sketch_kernels",
                  "transfer_sketch_kernels", "query_kernels", "candidates_per_type"):  # fmt: skip
            v = getattr(self, f)
            if not (isinstance(v, int) and not isinstance(v, bool) and v >= 1):
                raise ConfigError(f"GM2Params.{f} must be an int >= 1; got {v!r}")
        for f in ("sigma_normal", "cutoff"):
            if not getattr(self, f) > 0:
                raise ConfigError(f"GM2Params.{f} must be > 0; got {getattr(self, f)!r}")
        for f in ("transfer_weight", "evaluation_weight"):
            if not getattr(self, f) >= 0:
                raise ConfigError(f"GM2Params.{f} must be >= 0; got {getattr(self, f)!r}")
        if not self.survivors_per_grasp >= 1:
            raise ConfigError(
                f"GM2Params.survivors_per_grasp must be >= 1; got {self.survivors_per_grasp!r}"
            )

    def to_dict(self) -> dict:
        return dataclasses.asdict(self)

    @classmethod
    def from_dict(cls, d: dict) -> GM2Params:
        names = {f.name for f in dataclasses.fields(cls)}
        if unknown := set(d) - names:
            raise ConfigError(f"unknown GM2Params fields {sorted(unknown)}; known: {sorted(names)}")
        return cls(**d)
