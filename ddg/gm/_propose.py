"""GM1 proposal: transfer every grasp model onto a new cloud, generate, rank, make trajectories.

Proposals file (``.npz``, no pickle): ``waypoints`` (M, W, 7+D) float64, ``grasp_type`` (M,)
int16, ``likelihood`` (M,) float64 (log), ``rank`` (M,) int32, ``model_index`` (M,) int16, the
query densities' kernels for display ``density_positions`` (S, 3) float32, ``density_weights``
(S,) float32, ``density_model`` (S,) int16, ``density_link`` (S,) int16 (into ``hand.links``),
and ``meta`` (JSON: format version, hand, model names, their grasp types, link names).
"""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import numpy as np

from ddg.errors import ConfigError, DdgError, SensingError
from ddg.geometry import as_generator, quat_to_matrix
from ddg.gm._collision import PenetrationGrid, hand_points
from ddg.gm._generate import generate_grasps_batch
from ddg.gm._model import GraspModel, _load_npz, _save_npz
from ddg.gm._object_model import check_cloud, object_model
from ddg.gm._params import GM1Params
from ddg.gm._query import transfer
from ddg.hands import load_hand
from ddg.sim import straight_approach

__all__ = ["GM1", "PROPOSALS_FORMAT_VERSION", "Proposals"]

PROPOSALS_FORMAT_VERSION = 1


@dataclasses.dataclass(frozen=True, eq=False)
class Proposals:
    """Ranked GM1 grasps for one cloud, with the query densities they came from.

    Attributes:
        waypoints: (M, W, 7+D) float64 world-frame approach trajectories ending at the grasp.
        grasp_type: (M,) int index into GRASP_TYPES.
        likelihood: (M,) float64 log product of experts (eq. 8 plus the penetration expert,
            which also checks the table at the approach's start).
        rank: (M,) int, 0 = the highest likelihood overall.
        model_index: (M,) int, which grasp model produced each grasp.
        hand: hand name; model_names, model_types: per grasp model; links: ``hand.links``.
        density_*: the query densities' kernels, (S, ...) rows tagged by model and link.
    """

    waypoints: np.ndarray
    grasp_type: np.ndarray
    likelihood: np.ndarray
    rank: np.ndarray
    model_index: np.ndarray
    hand: str
    model_names: tuple[str, ...]
    model_types: tuple[int, ...]
    links: tuple[str, ...]
    density_positions: np.ndarray
    density_weights: np.ndarray
    density_model: np.ndarray
    density_link: np.ndarray

    def __len__(self) -> int:
        return len(self.likelihood)

    @property
    def grasps(self) -> np.ndarray:
        """(M, 7+D) the final waypoint of each trajectory."""
        return self.waypoints[:, -1]

    def best(self, n: int = 1) -> np.ndarray:
        """Indices of the ``n`` best proposals, best first."""
        return np.argsort(self.rank, kind="stable")[:n]

    def top(self, n: int) -> Proposals:
        """The ``n`` best proposals, best first and re-ranked 0..n−1 (densities kept whole)."""
        if not (isinstance(n, int | np.integer) and n >= 1):
            raise ConfigError(f"top must be an int >= 1; got {n!r}")
        idx = self.best(n)
        return dataclasses.replace(
            self,
            waypoints=self.waypoints[idx],
            grasp_type=self.grasp_type[idx],
            likelihood=self.likelihood[idx],
            rank=np.arange(len(idx)),
            model_index=self.model_index[idx],
        )

    def query_samples(self, grasp_type: int) -> dict[str, tuple[np.ndarray, np.ndarray]]:
        """Link name → (positions (K, 3) m, weights (K,)) of the query densities of every model
        of ``grasp_type`` (weights sum to 1 per model and link)."""
        models = [m for m, t in enumerate(self.model_types) if t == grasp_type]
        out: dict[str, tuple[np.ndarray, np.ndarray]] = {}
        sel = np.isin(self.density_model, models)
        for li in np.unique(self.density_link[sel]):
            s = sel & (self.density_link == li)
            out[self.links[li]] = (self.density_positions[s], self.density_weights[s])
        return out

    def save(self, path: str | Path) -> Path:
        """Write to ``path`` (.npz, no pickle), atomically."""
        meta = {
            "format_version": PROPOSALS_FORMAT_VERSION,
            "hand": self.hand,
            "model_names": list(self.model_names),
            "model_types": [int(t) for t in self.model_types],
            "links": list(self.links),
        }
        return _save_npz(path, {
            "waypoints": self.waypoints.astype(np.float64),
            "grasp_type": self.grasp_type.astype(np.int16),
            "likelihood": self.likelihood.astype(np.float64),
            "rank": self.rank.astype(np.int32),
            "model_index": self.model_index.astype(np.int16),
            "density_positions": self.density_positions.astype(np.float32),
            "density_weights": self.density_weights.astype(np.float32),
            "density_model": self.density_model.astype(np.int16),
            "density_link": self.density_link.astype(np.int16),
            "meta": np.array(json.dumps(meta)),
        })  # fmt: skip

    @classmethod
    def load(cls, path: str | Path) -> Proposals:
        """Read proposals written by :meth:`save`; a bad file is one DdgError."""
        a = _load_npz(path)
        need = {
            "waypoints", "grasp_type", "likelihood", "rank", "model_index", "meta",
            "density_positions", "density_weights", "density_model", "density_link",
        }  # fmt: skip
        if missing := need - set(a):
            raise DdgError(f"{path}: missing arrays {sorted(missing)}; not a proposals file")
        meta = json.loads(str(a["meta"]))
        if meta.get("format_version", 0) > PROPOSALS_FORMAT_VERSION:
            raise DdgError(f"{path}: proposals format {meta['format_version']} is newer than "
                           f"this ddg reads ({PROPOSALS_FORMAT_VERSION}); upgrade ddg")  # fmt: skip
        return cls(
            a["waypoints"], a["grasp_type"].astype(int), a["likelihood"], a["rank"].astype(int),
            a["model_index"].astype(int), meta["hand"], tuple(meta["model_names"]),
            tuple(meta["model_types"]), tuple(meta["links"]), a["density_positions"],
            a["density_weights"], a["density_model"].astype(int), a["density_link"].astype(int),
        )  # fmt: skip


class GM1:
    """Up to ten grasp models of one hand; :meth:`propose` makes ranked grasps for a new cloud."""

    MAX_MODELS = 10

    def __init__(self, models, params: GM1Params | None = None) -> None:
        models = tuple(models)
        if not 1 <= len(models) <= self.MAX_MODELS:
            raise ConfigError(f"GM1 holds 1 to {self.MAX_MODELS} grasp models; got {len(models)}")
        hands = {m.hand for m in models}
        if len(hands) != 1:
            raise ConfigError(f"GM1's grasp models must share one hand; got {sorted(hands)}")
        self.models = models
        self.params = params or models[0].params
        self.hand = load_hand(models[0].hand)
        self._hand_pts = hand_points(self.hand, self.params)

    def __repr__(self) -> str:
        return f"GM1({len(self.models)} models, hand={self.hand.name!r})"

    def propose(self, cloud_points, viewpoint, rng, per_type: int = 10) -> Proposals:
        """Ranked grasps for a single-view cloud.

        Args:
            cloud_points: (N, 3) world-frame object points, m (N ≥ 250 and ≥ the contact minimum).
            viewpoint: (3,) camera position, m (orients the normals).
            rng: Generator or seed; the same seed gives the same proposals bit for bit.
            per_type: grasps kept per grasp type (paper's GM1 data set: 10).

        Raises:
            SensingError: an empty, malformed or too small cloud, or too few valid features.
        """
        p = self.params
        om, grid = self._object(cloud_points, viewpoint, per_type)
        g = as_generator(rng)
        seeds = g.integers(0, 2**63, size=(len(self.models), 2))
        grasps, energy, model_idx, clear = [], [], [], []
        dens = {"p": [], "w": [], "m": [], "l": []}
        per_model = []
        for m, model in enumerate(self.models):  # ≤ 10 models; their searches run in one batch
            qds = [transfer(c, om, np.random.default_rng(seeds[m, 0] + i), p)
                   for i, c in enumerate(model.contacts)]  # fmt: skip
            per_model.append((model.config, qds, model.masses))
            for qd in qds:
                self._add_density(dens, m, qd)
        cands = generate_grasps_batch(self.hand, per_model, list(seeds[:, 1]), p, n_keep=per_type,
                                      grid=grid, hand_pts=self._hand_pts)  # fmt: skip
        for m, cand in enumerate(cands):
            grasps.append(cand.grasps)
            energy.append(cand.energy)
            model_idx.append(np.full(len(cand.energy), m))
            clear.append(cand.clear)
        grasps, energy, model_idx, clear = map(np.concatenate, (grasps, energy, model_idx, clear))
        return self._proposals(grasps, energy, model_idx, clear, per_type, dens)

    def _add_density(self, rows: dict, m: int, qd) -> None:
        """Append query density ``qd`` of model ``m`` to the display rows ``p``, ``w``, ``m``,
        ``l`` (positions, weights, model, link index)."""
        rows["p"].append(qd.positions.astype(np.float32))
        rows["w"].append(qd.weights.astype(np.float32))
        rows["m"].append(np.full(len(qd), m))
        rows["l"].append(np.full(len(qd), self.hand.links.index(qd.link)))

    def _object(self, cloud_points, viewpoint, per_type) -> tuple:
        """(object model, penetration grid) of a checked cloud; bad input is one clear error."""
        p = self.params
        pts = check_cloud(cloud_points, p)
        vp = np.asarray(viewpoint, dtype=np.float64)
        if vp.shape != (3,):
            raise SensingError(f"viewpoint must be (3,) metres; got {vp.shape}")
        if not (isinstance(per_type, int | np.integer) and per_type >= 1):
            raise ConfigError(f"per_type must be an int >= 1; got {per_type!r}")
        om = object_model(pts, vp, None, p)
        return om, PenetrationGrid.build(om, p)

    def _proposals(self, grasps, energy, model_idx, clear, per_type: int, dens: dict) -> Proposals:
        """The best ``per_type`` grasps of each grasp type, ranked by energy, with trajectories
        (``dens``: the query densities' rows as lists ``p``, ``w``, ``m``, ``l``); with
        ``drop_table_contacts`` only the grasps whose approach is ``clear`` of the table."""
        if self.params.drop_table_contacts and clear is not None:
            ok = np.asarray(clear, bool)
            grasps, energy, model_idx = grasps[ok], energy[ok], model_idx[ok]
            if not len(grasps):
                raise SensingError(
                    f"every one of the {len(ok)} grasps found touches the table on its approach; "
                    "nothing to propose for this view (an object too flat or too low to grasp "
                    "from it)"
                )
        types = np.array([self.models[m].grasp_type for m in model_idx], dtype=int)
        keep = np.zeros(len(energy), bool)
        for t in np.unique(types):  # ≤ 10 grasp types
            idx = np.flatnonzero(types == t)
            keep[idx[np.argsort(-energy[idx], kind="stable")[:per_type]]] = True
        grasps, energy, model_idx, types = grasps[keep], energy[keep], model_idx[keep], types[keep]
        rank = np.empty(len(energy), dtype=int)
        rank[np.argsort(-energy, kind="stable")] = np.arange(len(energy))
        return Proposals(
            waypoints=self.trajectories(grasps, model_idx),
            grasp_type=types, likelihood=energy, rank=rank, model_index=model_idx,
            hand=self.hand.name, model_names=tuple(mm.name for mm in self.models),
            model_types=tuple(mm.grasp_type for mm in self.models), links=self.hand.links,
            density_positions=np.concatenate(dens["p"]), density_weights=np.concatenate(dens["w"]),
            density_model=np.concatenate(dens["m"]), density_link=np.concatenate(dens["l"]),
        )  # fmt: skip

    def trajectories(self, grasps: np.ndarray, model_idx: np.ndarray) -> np.ndarray:
        """(M, W, 7+D) straight approaches along the palm normal, ``approach_distance`` long,
        joints from each model's pre-grasp h^t to the grasp (``ddg.sim.straight_approach``)."""
        p, h = self.params, self.hand
        normals = quat_to_matrix(grasps[:, 3:7]) @ h.palm_normal
        out = np.empty((len(grasps), p.n_waypoints, h.waypoint_dim))
        for i, (w, n, m) in enumerate(zip(grasps, normals, model_idx, strict=True)):  # kept only
            out[i] = straight_approach(w[:3], w[3:7], w[7:], n, p.approach_distance,
                                       p.n_waypoints, self.models[m].config.pregrasp)  # fmt: skip
        return out

    def save(self, path: str | Path) -> Path:
        """Write every grasp model to one .npz (no pickle), atomically."""
        arrays = {"meta": np.array(json.dumps({"format_version": 1, "n_models": len(self.models),
                                               "params": self.params.to_dict()}))}  # fmt: skip
        for m, model in enumerate(self.models):
            arrays.update(model.to_arrays(prefix=f"model{m}/"))
        return _save_npz(path, arrays)

    @classmethod
    def load(cls, path: str | Path) -> GM1:
        """Read a GM1 written by :meth:`save`; a bad file is one DdgError."""
        a = _load_npz(path)
        if "meta" not in a:
            raise DdgError(f"{path}: not a GM1 file (no meta)")
        meta = json.loads(str(a["meta"]))
        models = [GraspModel.from_arrays(a, prefix=f"model{m}/", where=str(path))
                  for m in range(int(meta["n_models"]))]  # fmt: skip
        return cls(models, GM1Params.from_dict(meta["params"]))
