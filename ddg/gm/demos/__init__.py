"""The ten demonstrated grasps the generative model learns from, one per grasp type.

Paper, "Data Efficient Learning of a Generative Grasp Model from Demonstration": each grasp
model is learned from one demonstration (the object's cloud from several views, the final
hand pose, the approach and the closing path). Here every demonstration is scripted from the
object's geometry (:mod:`ddg.gm.demos._recipes`), closed to contact kinematically, and checked
by a simulated trial; ``scripts/make_demonstrations.py`` re-creates the stored files.
"""

from ddg.gm.demos._build import (
    DATA_DIR,
    DEMO_FRICTION,
    DEMO_OBJECTS,
    build_demonstration,
    controlled_scene,
    demo_scene,
    demonstration_path,
    load_demonstrations,
    stored_outcome,
)
from ddg.gm.demos._contact import ObjectDistance, close_to_contact, link_distances
from ddg.gm.demos._plan import GraspPlan, finger_config, realise
from ddg.gm.demos._recipes import RECIPES, Setup
from ddg.gm.demos._record import APPROACH_M, demo_waypoints, record_demonstration
from ddg.gm.demos._sheet import draw_grasp, render_contact_sheet

__all__ = [
    "APPROACH_M",
    "DATA_DIR",
    "DEMO_FRICTION",
    "DEMO_OBJECTS",
    "RECIPES",
    "GraspPlan",
    "ObjectDistance",
    "Setup",
    "build_demonstration",
    "close_to_contact",
    "controlled_scene",
    "demo_scene",
    "demo_waypoints",
    "demonstration_path",
    "draw_grasp",
    "finger_config",
    "link_distances",
    "load_demonstrations",
    "realise",
    "record_demonstration",
    "render_contact_sheet",
    "stored_outcome",
]
