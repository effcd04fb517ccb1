"""GM2 (Kopicki et al. IJRR 2019; this paper's section "Improved Generative Learning"): GM1's
product of experts with view-based grasp models, clustered contact models, and transfer and
evaluation by a distance between contact models.

Readings of the paper's three differences (it refers to the 2019 paper for details):

1. **Object view model** ("the learning of grasp models is done per view ... seven viewpoints,
   seven grasp models"): each demonstration's cloud is kept per viewpoint (its ``view_index``);
   view v's object model sees only view v's points, and a link gets a contact model only where
   that view shows ``view_min_contact_points`` features within δ of it. A finger behind the
   object in that view has no contact expert, so the hand-configuration model alone places it:
   it may "float" behind the unseen back surface. Each view with ``view_min_contacts`` contact
   models is a grasp model (name ``DEMO@vV``) with the demonstration's configuration model.
2. **Clustering contact models**: per link, the view models' contact models are clustered by
   affinity propagation (``_cluster.py``) on the similarity −S(a, b) of ``_divergence.py``;
   each cluster's exemplar is its prototype (our reading of "a cluster prototype": the member
   most representative of the cluster, itself a contact model, so it transfers like one), and
   every member is replaced by it. Transfer then runs once per prototype, not per
   demonstration × view, and the models are stored once per prototype.
3. **Transfer and evaluation with the distance**: a query kernel (a link pose drawn as GM1's
   eq. 7 draws it) is weighted also by exp(−½ D(M‖O | T)), how much of the prototype's contact
   the link would find on the new object at that pose; and after the search every survivor's
   energy adds −½ Σ_i D(M_i‖O | T_i) over its contact links before the grasps are cut to
   ``per_type``. Both favour contacts like the demonstrated ones (the paper: "more
   conservative"). The search itself climbs GM1's energy (the divergence per step would cost a
   neighbour search per kernel sketch and candidate).

The search budget is per grasp type (``candidates_per_type``, shared by the type's view
models), so its cost does not grow with the number of views. The paper's DS2 keeps up to 50
grasps per grasp type.

File format (``.npz``, no pickle): ``meta`` (JSON: format version, hand, GM1 and GM2 params,
per view model its name, grasp type, view and prototype ids, per prototype its link), per view
model ``model{m}/config/{...}`` and per prototype ``proto{p}/{u,curvatures,weights,points,
distances}``.
"""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import numpy as np
from scipy.special import logsumexp

from ddg.errors import ConfigError, DdgError, SensingError
from ddg.geometry import as_generator, pose_to_matrix
from ddg.gm._cluster import affinity_propagation
from ddg.gm._config_model import ConfigModel
from ddg.gm._contact import ContactModel, learn_contact_models
from ddg.gm._demonstration import Demonstration
from ddg.gm._divergence import (
    ContactSketch,
    KernelScales,
    contact_distance_matrix,
    divergence_at_poses,
)
from ddg.gm._generate import generate_grasps_batch
from ddg.gm._gm2_params import GM2Params
from ddg.gm._model import _CONFIG_FIELDS, _CONTACT_FIELDS, GraspModel, _load_npz, _save_npz
from ddg.gm._object_model import ObjectModel, object_model
from ddg.gm._params import GM1Params
from ddg.gm._propose import GM1, Proposals
from ddg.gm._query import QueryDensity, transfer
from ddg.hands import Hand, fk, load_hand

__all__ = ["GM2", "GM2_FORMAT_VERSION", "learn_gm2"]

GM2_FORMAT_VERSION = 1


def _scales(p: GM1Params, q: GM2Params) -> KernelScales:
    return KernelScales(p.sigma_p, q.sigma_normal, p.sigma_r, q.cutoff)


def _view_models(demo: Demonstration, hand: Hand, p: GM1Params, q: GM2Params):
    """[(view, contact models)] of the demonstration's views with enough contact models."""
    vp = dataclasses.replace(p, min_contact_points=q.view_min_contact_points)
    found = []
    for v in range(len(demo.viewpoints)):  # a handful of views
        sel = np.asarray(demo.view_index) == v
        if sel.sum() < p.min_cloud_points:
            continue
        try:
            om = object_model(np.asarray(demo.cloud)[sel], demo.viewpoints[v], None, vp)
        except SensingError:
            continue
        found.append((v, learn_contact_models(hand, demo.grasp, om, vp)))
    kept = [(v, c) for v, c in found if len(c) >= q.view_min_contacts]
    if not kept and found:
        best = max(found, key=lambda vc: len(vc[1]))
        kept = [best] if best[1] else []
    return kept


def learn_gm2(
    demos, hand: Hand | str = "dlr2", params: GM1Params | None = None,
    gm2_params: GM2Params | None = None,
) -> GM2:  # fmt: skip
    """Learn GM2 from demonstrations: view models, then per-link clustering (module doc)."""
    p, q = params or GM1Params(), gm2_params or GM2Params()
    hand = load_hand(hand) if isinstance(hand, str) else hand
    demos = list(demos)
    if not demos:
        raise ConfigError("GM2 needs at least one demonstration")
    views = []  # (demo, view, contacts, config)
    for d in demos:  # ten demonstrations
        if d.hand != hand.name:
            raise ConfigError(f"demonstration {d.name!r} is for hand {d.hand!r}, not {hand.name!r}")
        config = ConfigModel.learn(d.grasp_config, d.pregrasp_config, hand.lower, hand.upper, p)
        vms = _view_models(d, hand, p, q)
        if not vms:
            raise ConfigError(
                f"demonstration {d.name!r}: no view shows {q.view_min_contact_points} features "
                f"within δ = {p.delta} m of any link"
            )
        views += [(d, v, c, config) for v, c in vms]
    # Per link, cluster its contact models over every view model; members → their exemplar.
    members: dict[str, list[tuple[int, int]]] = {}
    for m, (_, _, contacts, _) in enumerate(views):
        for k, c in enumerate(contacts):
            members.setdefault(c.link, []).append((m, k))
    scales = _scales(p, q)
    protos: list[ContactModel] = []
    assign: dict[tuple[int, int], int] = {}
    for link in (name for name in hand.links if name in members):  # ≤ 16 links
        ms = members[link]
        cms = [views[m][2][k] for m, k in ms]
        sketches = [ContactSketch.of(c, q.sketch_kernels, np.random.default_rng(i))
                    for i, c in enumerate(cms)]  # fmt: skip
        ex, labels = affinity_propagation(-contact_distance_matrix(sketches, scales),
                                          q.preference)  # fmt: skip
        ids = [len(protos) + i for i in range(len(ex))]
        protos += [cms[e] for e in ex]
        for (m, k), lab in zip(ms, labels, strict=True):
            assign[(m, k)] = ids[lab]
    models = []
    proto_ids = []
    for m, (d, v, contacts, config) in enumerate(views):
        ids = [assign[(m, k)] for k in range(len(contacts))]
        proto_ids.append(tuple(ids))
        models.append(GraspModel(f"{d.name}@v{v}", int(d.grasp_type), hand.name,
                                 tuple(protos[i] for i in ids), config, p))  # fmt: skip
    return GM2(models, proto_ids, protos, p, q)


def transfer_conservative(
    cm: ContactModel, sketch: ContactSketch, om: ObjectModel, rng, p: GM1Params, q: GM2Params
) -> QueryDensity:
    """GM1's transfer (eq. 7), each kernel's weight times exp(−½ w D(M‖O | T)) (module doc)."""
    qd = transfer(cm, om, rng, dataclasses.replace(p, n_query_kernels=q.query_kernels))
    if q.transfer_weight == 0:
        return qd
    T = pose_to_matrix(qd.positions, qd.quats)
    lw = qd.log_weights - 0.5 * q.transfer_weight * divergence_at_poses(sketch, T, om,
                                                                         _scales(p, q))  # fmt: skip
    lw = lw - logsumexp(lw)
    keep = lw >= lw.max() + np.log(p.min_relative_weight)
    lw = lw[keep] - logsumexp(lw[keep])
    return dataclasses.replace(qd, positions=qd.positions[keep], quats=qd.quats[keep],
                               log_weights=lw)  # fmt: skip


class GM2(GM1):
    """View-based grasp models sharing clustered contact prototypes (module doc)."""

    MAX_MODELS = 500

    def __init__(self, models, proto_ids, prototypes, params: GM1Params | None = None,
                 gm2_params: GM2Params | None = None) -> None:  # fmt: skip
        super().__init__(models, params)
        self.proto_ids = tuple(tuple(int(i) for i in ids) for ids in proto_ids)
        self.prototypes = tuple(prototypes)
        self.gm2_params = gm2_params or GM2Params()
        if len(self.proto_ids) != len(self.models):
            raise ConfigError(
                f"{len(self.proto_ids)} prototype lists for {len(self.models)} models"
            )
        for m, ids in zip(self.models, self.proto_ids, strict=True):
            if any(not 0 <= i < len(self.prototypes) for i in ids) or len(ids) != len(m.contacts):
                raise ConfigError(f"GM2 model {m.name!r}: bad prototype ids {ids}")
        q = self.gm2_params
        self._sketch = [ContactSketch.of(c, q.sketch_kernels, np.random.default_rng(i))
                        for i, c in enumerate(self.prototypes)]  # fmt: skip
        self._transfer_sketch = [
            ContactSketch.of(c, q.transfer_sketch_kernels, np.random.default_rng(i))
            for i, c in enumerate(self.prototypes)
        ]

    def __repr__(self) -> str:
        return (f"GM2({len(self.models)} view models, {len(self.prototypes)} contact prototypes, "
                f"hand={self.hand.name!r})")  # fmt: skip

    @property
    def n_kernels(self) -> int:
        """Contact kernels stored (every prototype once)."""
        return sum(len(c) for c in self.prototypes)

    def propose(self, cloud_points, viewpoint, rng, per_type: int = 50) -> Proposals:
        """Ranked grasps for a single-view cloud (as :meth:`GM1.propose`; paper's DS2: 50 per
        grasp type)."""
        p, q = self.params, self.gm2_params
        om, grid = self._object(cloud_points, viewpoint, per_type)
        g = as_generator(rng)
        seeds = g.integers(0, 2**63, size=(len(self.models) + len(self.prototypes)))
        used = sorted({i for ids in self.proto_ids for i in ids})
        qds = {i: transfer_conservative(self.prototypes[i], self._transfer_sketch[i], om,
                                        np.random.default_rng(seeds[len(self.models) + i]), p, q)
               for i in used}  # fmt: skip
        types = np.array([m.grasp_type for m in self.models])
        n_of_type = {int(t): int(np.sum(types == t)) for t in np.unique(types)}
        per_model = [(m.config, [qds[i] for i in ids], m.masses)  # its contacts: prototypes
                     for m, ids in zip(self.models, self.proto_ids, strict=True)]  # fmt: skip
        # One batch; a model's candidates and survivors are its type's budget / its type's models.
        share = [n_of_type[int(t)] for t in types]
        starts = [max(1, -(-q.candidates_per_type // k)) for k in share]
        keeps = [max(1, int(np.ceil(q.survivors_per_grasp * per_type / k))) for k in share]
        out = generate_grasps_batch(self.hand, per_model, list(seeds[: len(self.models)]), p,
                                    n_keep=keeps, grid=grid, hand_pts=self._hand_pts,
                                    n_candidates=starts)  # fmt: skip
        grasps = np.concatenate([c.grasps for c in out])
        energy = np.concatenate([c.energy for c in out])
        model_idx = np.concatenate([np.full(len(c.energy), m) for m, c in enumerate(out)])
        clear = np.concatenate([c.clear for c in out])
        energy = energy - 0.5 * q.evaluation_weight * self.contact_divergence(grasps, model_idx, om)
        return self._proposals(grasps, energy, model_idx, clear, per_type, self._densities(qds))

    def contact_divergence(self, grasps: np.ndarray, model_idx: np.ndarray, om) -> np.ndarray:
        """(M,) Σ_i D(M_i‖O | T_i) over each grasp's contact links (its model's prototypes)."""
        T = fk(self.hand, grasps)
        out = np.zeros(len(grasps))
        scales = _scales(self.params, self.gm2_params)
        for m in np.unique(model_idx):  # view models with grasps
            sel = np.flatnonzero(model_idx == m)
            for i in self.proto_ids[m]:
                li = self.hand.links.index(self.prototypes[i].link)
                out[sel] += divergence_at_poses(self._sketch[i], T[sel, li], om, scales)
        return out

    def _densities(self, qds: dict[int, QueryDensity]) -> dict[str, list]:
        """The query densities' rows for display, each (grasp type, prototype) once, tagged
        with the first model of that type that uses it."""
        rows: dict[str, list] = {"p": [], "w": [], "m": [], "l": []}
        seen = set()
        for m, (model, ids) in enumerate(zip(self.models, self.proto_ids, strict=True)):
            for i in ids:
                if (model.grasp_type, i) in seen:
                    continue
                seen.add((model.grasp_type, i))
                self._add_density(rows, m, qds[i])
        return rows

    def save(self, path: str | Path) -> Path:
        """Write the view models and the prototypes to one .npz (no pickle), atomically."""
        meta = {
            "format": "ddg-gm2", "format_version": GM2_FORMAT_VERSION, "hand": self.hand.name,
            "params": self.params.to_dict(), "gm2_params": self.gm2_params.to_dict(),
            "models": [{"name": m.name, "grasp_type": int(m.grasp_type), "prototypes": list(ids)}
                       for m, ids in zip(self.models, self.proto_ids, strict=True)],
            "prototype_links": [c.link for c in self.prototypes],
        }  # fmt: skip
        arrays = {"meta": np.array(json.dumps(meta))}
        for m, model in enumerate(self.models):
            for k, v in model.config.to_arrays().items():
                arrays[f"model{m}/config/{k}"] = v
        for i, c in enumerate(self.prototypes):
            for f in _CONTACT_FIELDS:
                arrays[f"proto{i}/{f}"] = np.asarray(getattr(c, f))
        return _save_npz(path, arrays)

    @classmethod
    def load(cls, path: str | Path) -> GM2:
        """Read a GM2 written by :meth:`save`; a bad file is one DdgError."""
        a = _load_npz(path)
        try:
            meta = json.loads(str(a["meta"]))
            if meta.get("format") != "ddg-gm2":
                raise DdgError(f"{path}: not a GM2 file (format {meta.get('format')!r})")
            if meta["format_version"] > GM2_FORMAT_VERSION:
                raise DdgError(f"{path}: GM2 format {meta['format_version']} is newer than this "
                               f"ddg reads ({GM2_FORMAT_VERSION}); upgrade ddg")  # fmt: skip
            p = GM1Params.from_dict(meta["params"])
            protos = [ContactModel(link, *(a[f"proto{i}/{f}"] for f in _CONTACT_FIELDS))
                      for i, link in enumerate(meta["prototype_links"])]  # fmt: skip
            models, ids = [], []
            for m, mm in enumerate(meta["models"]):
                config = ConfigModel.from_arrays(
                    {k: a[f"model{m}/config/{k}"] for k in _CONFIG_FIELDS}
                )
                ids.append(tuple(mm["prototypes"]))
                models.append(GraspModel(mm["name"], int(mm["grasp_type"]), meta["hand"],
                                         tuple(protos[i] for i in ids[-1]), config, p))  # fmt: skip
        except KeyError as e:
            raise DdgError(f"{path}: not a GM2 file (missing {e})") from None
        return cls(models, ids, protos, p, GM2Params.from_dict(meta["gm2_params"]))
