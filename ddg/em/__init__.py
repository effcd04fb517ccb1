"""Evaluative models: EM1 (VGG-16 + FC add), EM2 (ResNet-50 + tiled add), EM3 (VGG-16 + 1-D conv).

Input: an EM image (224, 224, 3) float32 from ``ddg.sensing.em_image`` and a grasp vector
(280,) float32 — 10 camera-frame waypoints × [px, py, pz, qw, qx, qy, qz, 20 joints] flattened,
then the 10-way grasp-type one-hot. Output: 2 logits [failure, success]; softmax gives the
probability of success. ``preset="lite"`` keeps each structure at 1/8 width and 112 px.

EM-G (``ddg.em.EMG``, ours) takes the same camera-frame grasp vectors but reads the view's object
cloud from the hand's own frames instead of an image; ``make_ranker`` gives the right ranker
for any loaded checkpoint.

Training reads a store into memory (``ddg.em._store_source.store_source``, ``emg_samples``) or
streams it with bounded memory (``StoreStream``, ``emg_stream``); ``train_em`` and ``train_emg``
take either.

Without ImageNet weights, ``pretrain_trunk`` pre-trains the VGG-16 / ResNet-50 trunks on
rendered depth views (``render_pretrain_set``); ``shipped_trunk(arch, preset)`` is the shipped
file to pass as ``backbone_weights``.
"""

from ddg.em._checkpoint import (
    CHECKPOINT_FORMAT,
    CHECKPOINT_VERSION,
    load_checkpoint,
    make_ranker,
    save_checkpoint,
    sidecar_path,
)
from ddg.em._config import ARCHS, GRASP_DIM, N_TYPES, N_WAYPOINTS, PRESETS, EMConfig, InputNorm
from ddg.em._emg import EMG, EMGConfig, EMGInput, EMGRanker, EMGView, emg_view
from ddg.em._emg_train import EMGSamples, emg_samples, emg_stream, train_emg
from ddg.em._inputs import (
    grasp_vector,
    image_tensor,
    split_grasp_vector,
    to_camera_frame,
    to_world_frame,
)
from ddg.em._models import EM1, EM2, EM3, EvaluativeModel, build_model
from ddg.em._pretrain import TRUNK_ARCHS, PretextNet, pretrain_trunk, shipped_trunk
from ddg.em._pretrain_data import PretrainSetConfig, render_pretrain_set
from ddg.em._ranker import EMRanker, ViewFeatures
from ddg.em._saliency import (
    GraspSaliency,
    OcclusionMap,
    grasp_saliency,
    move_grasp,
    occlusion_map,
)
from ddg.em._sampling import BALANCE_MODES, SamplingPolicy
from ddg.em._shipped import CHECKPOINT_SUFFIXES, SHIPPED_DIR, find_checkpoints, shipped_checkpoint
from ddg.em._sources import OUTCOMES, ArraySource, SampleTags, as_source
from ddg.em._stream import EpochPlan, StoreStream, StreamBatch
from ddg.em._synthetic import synthetic_source
from ddg.em._train import EpochRecord, TrainResult, fit_input_norm, train_em

__all__ = [
    "CHECKPOINT_SUFFIXES",
    "SHIPPED_DIR",
    "find_checkpoints",
    "shipped_checkpoint",
    "ARCHS",
    "BALANCE_MODES",
    "CHECKPOINT_FORMAT",
    "CHECKPOINT_VERSION",
    "EM1",
    "EM2",
    "EM3",
    "EMG",
    "EMGConfig",
    "EMGInput",
    "EMGRanker",
    "EMGSamples",
    "EMGView",
    "EpochPlan",
    "GraspSaliency",
    "OcclusionMap",
    "GRASP_DIM",
    "N_TYPES",
    "N_WAYPOINTS",
    "OUTCOMES",
    "TRUNK_ARCHS",
    "PRESETS",
    "ArraySource",
    "EMConfig",
    "EMRanker",
    "EpochRecord",
    "EvaluativeModel",
    "InputNorm",
    "PretextNet",
    "PretrainSetConfig",
    "SampleTags",
    "SamplingPolicy",
    "StoreStream",
    "StreamBatch",
    "TrainResult",
    "ViewFeatures",
    "as_source",
    "build_model",
    "emg_samples",
    "emg_stream",
    "emg_view",
    "make_ranker",
    "pretrain_trunk",
    "render_pretrain_set",
    "shipped_trunk",
    "train_emg",
    "fit_input_norm",
    "grasp_saliency",
    "grasp_vector",
    "move_grasp",
    "occlusion_map",
    "image_tensor",
    "load_checkpoint",
    "save_checkpoint",
    "sidecar_path",
    "split_grasp_vector",
    "synthetic_source",
    "to_camera_frame",
    "to_world_frame",
    "train_em",
]
