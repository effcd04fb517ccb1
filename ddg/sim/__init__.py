"""MuJoCo simulation of the paper's grasp trial: model assembly, trial, outcome, recording.

A trial (paper, "The Simulated Grasp Data Set"; DESIGN.md §4): collision precheck of the hand's
path against the table alone, approach along the waypoints, close, lift 1 m, hold 2 s. Outcomes
are ``success | failure | collided`` with a failure cause from :data:`CAUSES`.
"""

from ddg.sim._assembly import SimModel, build_model, model_for_scene
from ddg.sim._config import CAUSES, OUTCOMES, PHASES, Cause, Outcome, Phase, TrialConfig
from ddg.sim._contacts import (
    FingerContacts,
    PrecheckSweep,
    TableContacts,
    finger_contacts,
    frame_finger_table,
    precheck_sweep,
    table_contacts,
)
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
from ddg.sim._timeline import (
    CAUSE_TEXT,
    OUTCOME_TEXT,
    CauseMoment,
    PhaseSpan,
    cause_moment,
    explain_cause,
    object_lift,
    phase_names,
    phase_spans,
    timeline_label,
    wrist_lift,
)
from ddg.sim._trial import TrialHook, TrialResult, simulate

__all__ = [
    "CAUSES",
    "CAUSE_TEXT",
    "OUTCOMES",
    "OUTCOME_TEXT",
    "PHASES",
    "Cause",
    "CauseMoment",
    "FingerContacts",
    "ObjectRecipe",
    "Outcome",
    "Phase",
    "PhaseSpan",
    "PrecheckSweep",
    "SimModel",
    "TableContacts",
    "TrialConfig",
    "TrialHook",
    "TrialJob",
    "TrialRecording",
    "TrialResult",
    "build_model",
    "cause_moment",
    "explain_cause",
    "finger_contacts",
    "frame_finger_table",
    "interpolate_path",
    "load_grasps",
    "model_for_scene",
    "object_lift",
    "palm_extents",
    "phase_names",
    "phase_spans",
    "pinch_config",
    "pinch_grasp_for_plate",
    "power_grasp_for_cylinder",
    "precheck_sweep",
    "resolve_target",
    "simulate",
    "simulate_from_file",
    "simulate_many",
    "straight_approach",
    "table_contacts",
    "timeline_label",
    "wrist_lift",
]
