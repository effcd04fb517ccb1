"""Generative grasp models: GM1 (Kopicki et al. IJRR 2015) and GM2 (Kopicki et al. IJRR 2019)
learned from demonstrations.

Learning (paper eq. 1-6): an object model of the demonstration's cloud, a contact model per finger
link near the object at the grasp, a hand-configuration model along the closing path. Transfer
(eq. 7): each contact model becomes a query density on a new cloud. Generation (eq. 8): sample,
then hill-climb the product of experts; rank; make approach trajectories. ``default_gm1`` is
the shipped GM1 (one model per shipped demonstration), learned once and cached on disk. GM2
(``_gm2.py``) learns a grasp model per view of each demonstration, clusters the contact models
by a divergence between them, and transfers and scores grasps with that divergence;
``default_gm2`` is the shipped one.
"""

from ddg.gm._collision import PenetrationGrid, hand_points
from ddg.gm._config_model import ConfigModel
from ddg.gm._contact import ContactModel, learn_contact_models
from ddg.gm._demonstration import DEMO_FORMAT_VERSION, GRASP_TYPES, Demonstration
from ddg.gm._generate import Candidates, generate_grasps
from ddg.gm._gm2 import GM2, learn_gm2
from ddg.gm._gm2_params import GM2Params
from ddg.gm._model import MODEL_FORMAT_VERSION, GraspModel, learn_grasp_model
from ddg.gm._object_model import ObjectModel, object_model
from ddg.gm._params import GM1Params
from ddg.gm._pretrained import default_gm, default_gm1, default_gm2
from ddg.gm._propose import GM1, PROPOSALS_FORMAT_VERSION, Proposals
from ddg.gm._query import QueryDensity, transfer

__all__ = [
    "DEMO_FORMAT_VERSION",
    "GM1",
    "GM2",
    "GM2Params",
    "GRASP_TYPES",
    "MODEL_FORMAT_VERSION",
    "PROPOSALS_FORMAT_VERSION",
    "Candidates",
    "ConfigModel",
    "ContactModel",
    "Demonstration",
    "GM1Params",
    "GraspModel",
    "ObjectModel",
    "PenetrationGrid",
    "Proposals",
    "QueryDensity",
    "default_gm",
    "default_gm1",
    "default_gm2",
    "generate_grasps",
    "hand_points",
    "learn_contact_models",
    "learn_gm2",
    "learn_grasp_model",
    "object_model",
    "transfer",
]
