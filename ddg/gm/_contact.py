"""Contact models (paper eq. 3-4): per finger link, the object features near it at the grasp.

A contact model of link i is a weighted set of kernels, one per feature j within δ of the link's
collision surface at the demonstrated grasp: ``u_j = T_feature_j⁻¹ T_link`` (the link's pose in
the feature's frame), the feature's curvatures ``r_j`` and the weight
``w_j = exp(−λ‖p_j − a_j‖²)`` with ``a_j`` the closest point of the link (eq. 4). Distances use
the link's collision mesh (``ddg.hands.link_meshes(hand, "collision")``) posed by ``fk`` and
trimesh's closest-point query; a feature inside a (watertight) link counts as distance 0.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import trimesh

from ddg.errors import ConfigError
from ddg.geometry import invert
from ddg.gm._object_model import ObjectModel
from ddg.gm._params import GM1Params
from ddg.hands import Hand, fk, link_meshes

__all__ = ["ContactModel", "learn_contact_models"]


@dataclasses.dataclass(frozen=True, eq=False)
class ContactModel:
    """Contact model of one link (eq. 3). K kernels, weights not normalised (their sum is the
    model's mass, which generation uses to pick a query density).

    Attributes:
        link: link name (one of ``Hand.links``).
        u: (K, 4, 4) float64 T_feature_link, the link pose in each feature's frame (m).
        curvatures: (K, 2) float64 feature curvatures r_j, 1/m.
        weights: (K,) float64 w_j in (0, 1] (eq. 4).
        points: (K, 3) float64 world feature positions at learning (for display), m.
        distances: (K,) float64 feature-to-link distances ‖p_j − a_j‖ < δ, m.
    """

    link: str
    u: np.ndarray
    curvatures: np.ndarray
    weights: np.ndarray
    points: np.ndarray
    distances: np.ndarray

    def __post_init__(self) -> None:
        k = len(self.weights)
        shapes = {"u": (k, 4, 4), "curvatures": (k, 2), "points": (k, 3), "distances": (k,)}
        for name, shape in shapes.items():
            if np.shape(getattr(self, name)) != shape:
                raise ConfigError(
                    f"contact model {self.link!r}: {name} must be {shape}; "
                    f"got {np.shape(getattr(self, name))}"
                )
        if k == 0 or not np.all(self.weights > 0):
            raise ConfigError(f"contact model {self.link!r}: needs K > 0 positive weights")

    def __len__(self) -> int:
        return len(self.weights)

    @property
    def mass(self) -> float:
        """Σ_j w_j (the normaliser Z of eq. 3)."""
        return float(np.sum(self.weights))


def learn_contact_models(
    hand: Hand, grasp: np.ndarray, om: ObjectModel, params: GM1Params | None = None
) -> tuple[ContactModel, ...]:
    """Contact models of every link of ``hand`` with ≥ ``min_contact_points`` features within δ.

    Args:
        hand: the hand.
        grasp: (7+D,) wrist pose and joints of the demonstrated grasp (m, wxyz, rad).
        om: the demonstration's object model (world frame).
        params: δ, λ and the minimum count.

    Returns:
        Contact models in ``hand.links`` order; links with fewer features are left out (the
        original's rule: a sparse contact would transfer as noise).
    """
    params = params or GM1Params()
    grasp = np.asarray(grasp, dtype=np.float64)
    if grasp.shape != (hand.waypoint_dim,):
        raise ConfigError(
            f"grasp must be ({hand.waypoint_dim},) for {hand.name!r}; got {grasp.shape}"
        )
    T_world_link = fk(hand, grasp)
    meshes = link_meshes(hand, "collision")
    out = []
    for i, name in enumerate(hand.links):  # 16 links, once per learning
        mesh = meshes[name]
        if len(mesh.faces) == 0:
            continue
        posed = mesh.copy()
        posed.apply_transform(T_world_link[i])
        # Only features within the link's bounding sphere + δ can be within δ of its surface.
        centre = posed.bounding_sphere.primitive.center
        radius = posed.bounding_sphere.primitive.radius
        near = np.asarray(om.tree.query_ball_point(centre, radius + params.delta), dtype=int)
        if len(near) < params.min_contact_points:
            continue
        _, dist, _ = trimesh.proximity.closest_point(posed, om.points[near])
        inside = (
            posed.contains(om.points[near]) if posed.is_watertight else np.zeros(len(near), bool)
        )
        dist = np.where(inside, 0.0, dist)
        keep = dist < params.delta
        if keep.sum() < params.min_contact_points:
            continue
        j = near[keep]
        u = invert(om.frames[j]) @ T_world_link[i]
        out.append(
            ContactModel(
                link=name,
                u=u,
                curvatures=om.curvatures[j].copy(),
                weights=np.exp(-params.lambda_ * dist[keep] ** 2),
                points=om.points[j].copy(),
                distances=dist[keep],
            )
        )
    return tuple(out)
