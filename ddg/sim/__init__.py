"""MuJoCo simulation of the paper's grasp trial: model assembly, trial, outcome, recording.

A trial (paper, "The Simulated Grasp Data Set"; DESIGN.md §4): collision precheck of the hand's
path against the table alone, approach along the waypoints, close, lift 1 m, hold 2 s. Outcomes
are ``success | failure | collided`` with a failure cause from :data:`CAUSES`.
"""

from ddg.sim._assembly import SimModel, build_model, model_for_scene
from ddg.sim._config import CAUSES, OUTCOMES, PHASES, Cause, Outcome, Phase, TrialConfig
from ddg.sim._many import TrialJob, load_grasps, simulate_from_file, simulate_many
from ddg.sim._path import interpolate_path
from ddg.sim._recipe import ObjectRecipe, resolve_target
from ddg.sim._recording import TrialRecording
from ddg.sim._scripted import (
    palm_extents,
    pinch_config,
    pinch_grasp_for_plate,
    power_grasp_for_cylinder,
    straight_approach,
)
from ddg.sim._trial import TrialHook, TrialResult, simulate

__all__ = [
    "CAUSES",
    "OUTCOMES",
    "PHASES",
    "Cause",
    "ObjectRecipe",
    "Outcome",
    "Phase",
    "SimModel",
    "TrialConfig",
    "TrialHook",
    "TrialJob",
    "TrialRecording",
    "TrialResult",
    "build_model",
    "interpolate_path",
    "load_grasps",
    "model_for_scene",
    "palm_extents",
    "pinch_config",
    "pinch_grasp_for_plate",
    "power_grasp_for_cylinder",
    "resolve_target",
    "simulate",
    "simulate_from_file",
    "simulate_many",
    "straight_approach",
]
