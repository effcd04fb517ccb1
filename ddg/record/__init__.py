"""Rerun recordings of scenes, GM candidates, densities, EM rankings, trials and GA/SA runs.

Every function logs to an explicit ``rr.RecordingStream`` (never rerun's global one), so a
viewer and tests can hold several. Entity tree (world z up, metres, seconds)::

    world/table, world/object, world/cameras/view_07, world/clouds/view_07   static scene
    world/candidates/rank_03 (+ /approach)      GM candidates, coloured by score: hand meshes
                                                for the best ranks, skeletons for the rest
    world/densities/<link>                      GM query densities (weighted points)
    world/trials/rank_03/{hand/<link>, object, contacts, forces, events}   on ``sim_time``
    world/tune/<method>/hand/<link>                                        on ``iteration``
    world/tune/<method>/final/<link>, tune/<method>/score       static: tuned grasp, bars
    ranking/<name>/<outcome>                    static bars: score per rank by trial outcome

A recording opens on ``sim_time`` with its 3-D views framed on the object; every plot is
static, so nothing waits for the user to pick a timeline.

Trajectories are sent column-wise (``rr.send_columns``). :func:`record_scene` writes one store
scene to an .rrd whose blueprint (built from ``layouts/rerun_scene.toml``) is stored in the file;
:func:`record_arrays` writes what a viewer shows from the arrays it holds (its ranking, tuning
and shown trial), under a name from :func:`unused_path` (bare ``.rrd`` names, never overwritten).
"""

from ddg.record._blueprint import (
    DEFAULT_LAYOUT,
    LayoutContext,
    build_blueprint,
    drop_empty_views,
    grid_layout,
    load_layout,
    views_showing,
    without_views,
)
from ddg.record._files import rrd_file_name, unused_path
from ddg.record._ranking import log_ranking
from ddg.record._scene import (
    DEPTH_METER,
    FULL_MESHES,
    crop_pinhole,
    log_candidates,
    log_densities,
    log_scene,
    mesh3d,
)
from ddg.record._screen import ShownTrial, ShownTuning, ShownWhy, entity_name, record_arrays
from ddg.record._store import APPLICATION_ID, GraspSelection, RecordSummary, record_scene
from ddg.record._style import rank_name, view_name
from ddg.record._trial import (
    ITERATION,
    SIM_TIME,
    key_frames,
    log_hand_static,
    log_trial,
    log_trial_keyframes,
    log_trial_per_frame,
    log_tuning,
)

__all__ = [
    "APPLICATION_ID",
    "DEFAULT_LAYOUT",
    "DEPTH_METER",
    "FULL_MESHES",
    "ITERATION",
    "SIM_TIME",
    "GraspSelection",
    "LayoutContext",
    "RecordSummary",
    "ShownTrial",
    "ShownWhy",
    "ShownTuning",
    "build_blueprint",
    "crop_pinhole",
    "drop_empty_views",
    "entity_name",
    "grid_layout",
    "key_frames",
    "load_layout",
    "log_candidates",
    "log_densities",
    "log_hand_static",
    "log_ranking",
    "log_scene",
    "log_trial",
    "log_trial_keyframes",
    "log_trial_per_frame",
    "log_tuning",
    "mesh3d",
    "rank_name",
    "record_arrays",
    "record_scene",
    "rrd_file_name",
    "unused_path",
    "view_name",
    "views_showing",
    "without_views",
]
