"""The trunk pre-training set: rendered single views of library objects with dense labels.

The paper initialises every EM's image trunk with ImageNet weights; none can be downloaded here,
so :mod:`ddg.em._pretrain` pre-trains the trunks on the very images the EMs see instead. This
module renders them. Each kept view of a scene (``ddg.capture.capture_scene``: 20 views, the
simulated Carmine's noise, a view kept with >= 250 object points) gives

- ``images``: (224, 224, 3) float16, the EM image exactly as the EM pipeline makes it: from
  the view's DDG depth PNG, ``em_image_from_ddg(ddg_depth_png(frame))``, as the store's
  training images, the GEA evaluation and the viewer give it to the EMs, then turned upright
  (both axes flipped back), as ``EMConfig.upright`` turns it before a pre-trained trunk. Not
  ``em_image(frame)``: its curvature channels come from the full-resolution depth, and on a few
  val views they correlated only 0.36 (H) and 0.26 (K) with the PNG-based ones, which the EMs
  actually see;
- ``normals``: (224, 224, 3) int8, the camera-frame (OpenCV) unit normal of the object surface
  each pixel's ray hits, turned to face the camera, times 127; 0 off the object. They are exact
  face normals of the raycast meshes (``DepthRenderer.hit_normals``), sampled at the camera
  pixels the upright image's pixels come from (:func:`upright_pixels`), so they also cover
  pixels the noise made invalid;
- ``mask``: (224, 224) uint8, 1 where the ray hits the object (``frame.labels ==
  OBJECT_LABEL``; the table and a stand are 0);
- the object's class index into ``ddg.objects.CLASSES``, its id and split, and the view ids.

Objects: only the library's train split is rendered for training and its val split for the
pretext's validation; test objects are refused, so the trunks never see them. Scene seeds are
``PRETRAIN_SEED_BASE + 1000·k + i`` for the k-th scene of the i-th library object: distinct
from the generation plan (``plan_scenes`` uses seeds 0, 1, ...) and from each other. A scene's
id is ``f"{object_id}-{seed}"``, so ``ddg.scene.scene_from_id`` re-creates it.

On disk (one chunk per scene, so re-running skips the scenes already written and an
interrupted run loses at most the scene in flight)::

    <root>/manifest.json          format, config, class names, per-chunk counts, render time
    <root>/chunks/<scene id>.npz  one scene's kept views (np.savez_compressed)

A chunk is written to ``<name>.tmp`` and renamed, and the manifest likewise, so Ctrl-C never
leaves a partial file under a final name. :func:`load_pretext_arrays` reads a split back into
memory at the pretext network's input side.
"""

from __future__ import annotations

import dataclasses
import json
import os
import time
from pathlib import Path

import numpy as np

from ddg.errors import ConfigError, DatasetError, known

__all__ = [
    "PRETRAIN_FORMAT",
    "PRETRAIN_SEED_BASE",
    "PretextArrays",
    "PretrainSetConfig",
    "camera_normals",
    "load_manifest",
    "load_pretext_arrays",
    "pretrain_seed",
    "read_chunks",
    "render_pretrain_set",
    "render_scene_views",
    "upright_pixels",
]

PRETRAIN_FORMAT = "ddg-pretrain-set/2"
"""The ``format`` field of ``manifest.json``."""
PRETRAIN_SEED_BASE = 1_000_000
"""Lowest scene seed of the pre-training set (the generation plan's seeds start at 0)."""
_SPLITS = ("train", "val")


@dataclasses.dataclass(frozen=True)
class PretrainSetConfig:
    """Which scenes the pre-training set renders."""

    scenes_per_object: int = 1
    """Scenes rendered per object (each with its own pose, scale and 20 views)."""
    n_views: int = 20
    """Views sampled per scene (the paper's 20); views with < 250 object points are dropped."""
    splits: tuple[str, ...] = _SPLITS
    """Library splits rendered: "train" (pretext training) and "val" (pretext validation)."""
    object_ids: tuple[str, ...] = ()
    """Render only these library objects (empty = every object of ``splits``)."""

    def __post_init__(self) -> None:
        object.__setattr__(self, "splits", tuple(self.splits))
        object.__setattr__(self, "object_ids", tuple(self.object_ids))
        if self.scenes_per_object < 1 or not 1 <= self.n_views <= 1000:
            raise ConfigError(
                f"scenes_per_object {self.scenes_per_object} must be >= 1 and n_views "
                f"{self.n_views} in [1, 1000]"
            )
        bad = [s for s in self.splits if s not in _SPLITS]
        if bad or not self.splits:
            raise ConfigError(
                f"pre-training splits {list(self.splits)}: use {known(_SPLITS)} (test objects "
                "are kept out of pre-training)"
            )

    def specs(self) -> list:
        """The ObjectSpecs to render, in library order; an id of a test object is refused."""
        from ddg.objects import library_specs

        lib = library_specs()
        if not self.object_ids:
            return [s for s in lib if s.split in self.splits]
        by_id = {s.object_id: s for s in lib}
        unknown = [o for o in self.object_ids if o not in by_id]
        if unknown:
            raise ConfigError(f"unknown object id(s) {unknown}; see `ddg objects list`")
        wrong = [o for o in self.object_ids if by_id[o].split not in self.splits]
        if wrong:
            raise ConfigError(
                f"object(s) {wrong} are not in the pre-training splits {list(self.splits)} "
                "(test objects are never rendered for pre-training)"
            )
        return [s for s in lib if s.object_id in set(self.object_ids)]


def pretrain_seed(library_index: int, k: int) -> int:
    """Scene seed of the ``k``-th pre-training scene of library object ``library_index``."""
    return PRETRAIN_SEED_BASE + 1000 * k + library_index


def upright_pixels() -> tuple[np.ndarray, np.ndarray]:
    """(224,) camera rows and (224,) camera cols that the upright EM image's rows/cols sample.

    The DDG PNG's pixel (i, j) samples ``crop_source_pixels(flip=True)``; turning the image
    upright reverses both lists.
    """
    from ddg.sensing import crop_source_pixels

    rr, cc = crop_source_pixels(flip=True)
    return rr[::-1].copy(), cc[::-1].copy()


def camera_normals(n_world: np.ndarray, view, rows=None, cols=None) -> np.ndarray:
    """World normals of pixels → camera-frame normals facing the camera, float32, same shape.

    ``n_world`` is (H, W, 3) for the whole image, or (h, w, 3) for the grid ``rows`` × ``cols``.
    ``n_cam = R_world_cam^T n_world``, flipped where it points away from the camera (n · ray >
    0); zero vectors stay zero.
    """
    R = view.T_world_cam[:3, :3].astype(np.float32)
    n = n_world.astype(np.float32) @ R  # row-vector form of R^T n
    rays = view.intrinsics.ray_directions().astype(np.float32)
    if rows is not None:
        rays = rays[np.ix_(rows, cols)]
    away = np.einsum("hwc,hwc->hw", n, rays) > 0
    n[away] *= -1.0
    return n


def render_scene_views(spec, k: int, library_index: int, n_views: int = 20) -> dict:
    """One scene's kept views with their labels (the arrays of one chunk, see module doc)."""
    from ddg.capture import capture_scene, scene_meshes
    from ddg.objects import CLASSES, make_object
    from ddg.scene import sample_scene
    from ddg.sensing import OBJECT_LABEL, DepthRenderer, ddg_depth_png, em_image_from_ddg

    obj = make_object(spec)
    seed = pretrain_seed(library_index, k)
    scene = sample_scene(obj, seed)
    renderer = DepthRenderer(scene_meshes(scene, obj), nthreads=1)
    cap = capture_scene(scene, obj, n_views=n_views, renderer=renderer)
    rr, cc = upright_pixels()
    sel = np.ix_(rr, cc)
    images, normals, masks = [], [], []
    for cv in cap.views:
        mask = cv.frame.labels[sel] == OBJECT_LABEL
        n = camera_normals(renderer.hit_normals(cv.view, rr, cc), cv.view, rr, cc)
        n[~mask] = 0.0
        image = em_image_from_ddg(ddg_depth_png(cv.frame), cv.view.intrinsics)[::-1, ::-1]
        images.append(image.astype(np.float16))
        normals.append(np.round(n * 127.0).astype(np.int8))
        masks.append(mask.astype(np.uint8))
    s = 224
    return {
        "images": np.stack(images) if images else np.zeros((0, s, s, 3), np.float16),
        "normals": np.stack(normals) if normals else np.zeros((0, s, s, 3), np.int8),
        "mask": np.stack(masks) if masks else np.zeros((0, s, s), np.uint8),
        "view_ids": np.array([cv.view_id for cv in cap.views], dtype=np.int16),
        "class_index": np.int16(CLASSES.index(spec.cls)),
        "object_id": np.str_(spec.object_id),
        "split": np.str_(spec.split),
        "seed": np.int64(seed),
    }


def _write_atomic(path: Path, write) -> None:
    tmp = path.with_name(path.name + ".tmp")
    try:
        with open(tmp, "wb") as f:
            write(f)
        os.replace(tmp, path)
    finally:
        tmp.unlink(missing_ok=True)


def load_manifest(root: str | os.PathLike) -> dict:
    """The ``manifest.json`` of a pre-training set; DatasetError if missing or of another format."""
    path = Path(root) / "manifest.json"
    if not path.is_file():
        raise DatasetError(f"{root} is not a pre-training set: {path} does not exist")
    m = json.loads(path.read_text())
    if m.get("format") != PRETRAIN_FORMAT:
        raise DatasetError(f"{path} has format {m.get('format')!r}; expected {PRETRAIN_FORMAT!r}")
    return m


def render_pretrain_set(
    root: str | os.PathLike, config: PretrainSetConfig | None = None, progress: bool = True
) -> dict:
    """Render (or finish rendering) the pre-training set at ``root``; returns the manifest.

    Scenes whose chunk exists are skipped, so the same call resumes an interrupted run, and a
    larger ``scenes_per_object`` adds scenes to an existing set.
    """
    from tqdm import tqdm

    from ddg.objects import CLASSES, library_specs

    config = config or PretrainSetConfig()
    root = Path(root)
    if root.exists() and not root.is_dir():
        raise ConfigError(f"pre-training set {root} is a file; expected a directory")
    if root.is_dir() and any(root.iterdir()) and not (root / "manifest.json").is_file():
        raise ConfigError(
            f"{root} is a non-empty directory without manifest.json, not a pre-training set; "
            "name a new or an existing set's directory"
        )
    chunks = root / "chunks"
    chunks.mkdir(parents=True, exist_ok=True)
    for stale in chunks.glob("*.tmp"):
        stale.unlink()
    index = {s.object_id: i for i, s in enumerate(library_specs())}
    manifest = _read_or_new(root)
    manifest["config"] = dataclasses.asdict(config)
    plan = [(s, k) for k in range(config.scenes_per_object) for s in config.specs()]
    todo = [(s, k) for s, k in plan if _chunk_name(s, k, index) not in manifest["chunks"]]
    bar = tqdm(total=len(plan), initial=len(plan) - len(todo), desc="pretrain scenes",
               unit="scene", disable=not progress)  # fmt: skip
    try:
        for s, k in todo:
            t0 = time.perf_counter()
            arrays = render_scene_views(s, k, index[s.object_id], config.n_views)
            name = _chunk_name(s, k, index)
            _write_atomic(chunks / f"{name}.npz", lambda f, a=arrays: np.savez_compressed(f, **a))
            n = len(arrays["view_ids"])
            manifest["chunks"][name] = {
                "object_id": s.object_id, "cls": s.cls, "split": s.split,
                "seed": int(arrays["seed"]), "images": n,
            }  # fmt: skip
            manifest["render_seconds"] += time.perf_counter() - t0
            manifest["rendered_images"] += n
            _save_manifest(root, manifest, CLASSES)
            bar.update(1)
            bar.set_postfix(images=_count(manifest), s_per_image=_per_image(manifest))
    finally:
        bar.close()
    _save_manifest(root, manifest, CLASSES)
    return manifest


def _chunk_name(spec, k: int, index: dict) -> str:
    return f"{spec.object_id}-{pretrain_seed(index[spec.object_id], k)}"


def _read_or_new(root: Path) -> dict:
    if (root / "manifest.json").is_file():
        # A chunk renamed into place just before an interrupt but missing from the manifest is
        # rendered again (same seed, same arrays).
        return load_manifest(root)
    return {"format": PRETRAIN_FORMAT, "chunks": {}, "render_seconds": 0.0, "rendered_images": 0}


def _count(m: dict) -> int:
    return sum(c["images"] for c in m["chunks"].values())


def _per_image(m: dict) -> float:
    return round(m["render_seconds"] / max(m["rendered_images"], 1), 3)


def _save_manifest(root: Path, m: dict, classes) -> None:
    m["classes"] = list(classes)
    m["images"] = {s: sum(c["images"] for c in m["chunks"].values() if c["split"] == s)
                   for s in _SPLITS}  # fmt: skip
    m["objects"] = {s: len({c["object_id"] for c in m["chunks"].values() if c["split"] == s})
                    for s in _SPLITS}  # fmt: skip
    m["seconds_per_image"] = _per_image(m)
    text = json.dumps(m, indent=1, sort_keys=True)
    _write_atomic(root / "manifest.json", lambda f: f.write(text.encode()))


def read_chunks(root: str | os.PathLike, split: str):
    """Yield each chunk of ``split`` as a dict of arrays (see module doc), in name order."""
    if split not in _SPLITS:
        raise ConfigError(f"unknown pre-training split {split!r}; known: {known(_SPLITS)}")
    root = Path(root)
    m = load_manifest(root)
    names = sorted(n for n, c in m["chunks"].items() if c["split"] == split)
    if not names:
        raise DatasetError(f"pre-training set {root} holds no {split} scenes")
    for name in names:
        path = root / "chunks" / f"{name}.npz"
        try:
            with np.load(path, allow_pickle=False) as z:
                yield {k: z[k] for k in z.files}
        except (OSError, ValueError) as exc:
            raise DatasetError(f"cannot read pre-training chunk {path}: {exc}") from exc


class PretextArrays:
    """One split of the pre-training set in memory, at the network's input side S.

    Attributes:
        images: (N, 3, S, S) float16 EM images resized as ``prepare_image`` (not normalised).
        fraction: (N, 1, S, S) float16 object fraction of each pixel (area-resized mask).
        normal_sum: (N, 3, S, S) float16 area-resized ``mask · normal`` (camera frame).
        labels: (N,) int64 class index into ``ddg.objects.CLASSES``.
        objects: (N,) object id of each image.
        stats: per-channel (mean, std) of the 224 px images, float64 (3,) each.
    """

    def __init__(self, images, fraction, normal_sum, labels, objects, stats) -> None:
        self.images, self.fraction, self.normal_sum = images, fraction, normal_sum
        self.labels, self.objects, self.stats = labels, objects, stats

    def __len__(self) -> int:
        return len(self.labels)


def load_pretext_arrays(root: str | os.PathLike, split: str, image_size: int) -> PretextArrays:
    """One split of a rendered set in memory, resized to ``image_size`` for the pretext net: the
    images as ``EvaluativeModel.prepare_image`` resizes them, the mask and normals by area."""
    import torch
    import torch.nn.functional as F

    ims, fr, ns, lab, objs = [], [], [], [], []
    s1, s2, n_px = np.zeros(3), np.zeros(3), 0
    for c in read_chunks(root, split):
        if not len(c["view_ids"]):
            continue
        x = torch.from_numpy(c["images"]).float().permute(0, 3, 1, 2)
        s1 += x.double().sum(dim=(0, 2, 3)).numpy()
        s2 += (x.double() ** 2).sum(dim=(0, 2, 3)).numpy()
        n_px += x.shape[0] * x.shape[2] * x.shape[3]
        m = torch.from_numpy(c["mask"]).float()[:, None]
        n = torch.from_numpy(c["normals"]).float().permute(0, 3, 1, 2) / 127.0
        if image_size != x.shape[-1]:
            size = (image_size, image_size)
            x = F.interpolate(x, size=size, mode="bilinear", align_corners=False, antialias=True)
            n = F.interpolate(n * m, size=size, mode="area")
            m = F.interpolate(m, size=size, mode="area")
        else:
            n = n * m
        ims.append(x.half())
        fr.append(m.half())
        ns.append(n.half())
        lab.append(np.full(len(x), int(c["class_index"])))
        objs += [str(c["object_id"])] * len(x)
    if not ims:
        raise DatasetError(f"pre-training set {root} has no kept {split} views")
    mean = s1 / n_px
    std = np.sqrt(np.maximum(s2 / n_px - mean**2, 1e-12))
    return PretextArrays(torch.cat(ims), torch.cat(fr), torch.cat(ns),
                         torch.from_numpy(np.concatenate(lab)).long(), np.array(objs),
                         (mean, std))  # fmt: skip
