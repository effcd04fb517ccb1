"""Hands: specs (TOML + MJCF), the built-in DLR/HIT-II-like "dlr2", Shadow, batched FK, meshes.

Waypoint vector (DESIGN.md section 2): ``[px, py, pz, qw, qx, qy, qz, j_0 .. j_{D-1}]``, the pose
of the hand's root ("wrist") body frame plus its D joints in ``Hand.joint_names`` order. For dlr2
the wrist frame has its origin at the wrist (centre of the palm's base), +z towards the middle
fingertip, +x the palm normal (the side the fingers close towards) and +y towards the thumb.
"""

from ddg.hands._fk import fk
from ddg.hands._fk_torch import fk_torch
from ddg.hands._hand import JOINT_TOLERANCE, QUAT_TOLERANCE, Hand, load_hand
from ddg.hands._meshes import hand_meshes, link_meshes
from ddg.hands._mjcf import MODEL_PREFIX, WELD_SOLREF, HandHandles, HandIds, attach
from ddg.hands._skeleton import skeleton_segments
from ddg.hands._spec import ActuatorSpec, Coupling, HandSpec, builtin_hands, read_spec

__all__ = [
    "JOINT_TOLERANCE",
    "MODEL_PREFIX",
    "QUAT_TOLERANCE",
    "WELD_SOLREF",
    "ActuatorSpec",
    "Coupling",
    "Hand",
    "HandHandles",
    "HandIds",
    "HandSpec",
    "attach",
    "builtin_hands",
    "fk",
    "fk_torch",
    "hand_meshes",
    "link_meshes",
    "load_hand",
    "read_spec",
    "skeleton_segments",
]
