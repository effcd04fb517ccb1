"""Image encodings of a depth view: the EM's 3-channel input and the original DDG 16-bit PNG."""

from __future__ import annotations

from dataclasses import replace
from functools import lru_cache
from pathlib import Path

import numpy as np
from PIL import Image
from scipy import ndimage

from ddg.errors import SensingError
from ddg.sensing._camera import Intrinsics, _rays
from ddg.sensing._cloud import check_depth
from ddg.sensing._depth import DepthFrame

__all__ = [
    "CROP_ROI",
    "DDG_MAX_RANGE",
    "EM_SIZE",
    "crop_source_pixels",
    "ddg_depth_from_png",
    "ddg_depth_png",
    "em_image",
    "image_curvatures",
    "read_ddg_png",
    "write_ddg_png",
]

#: The crop window (x, y, w, h) in pixels of a 640×480 image (the original simulator's roi).
CROP_ROI = (90, 10, 460, 460)
#: Side of the EM's square input image, pixels.
EM_SIZE = 224
#: Range in metres that maps to 65535 in the original DDG PNGs.
DDG_MAX_RANGE = 1.4
#: Curvature scale in metres: H·s and K·s² are squashed by tanh into (−1, 1).
CURVATURE_SCALE = 0.02
#: A depth step larger than this between neighbouring pixels (metres) is an occluding edge.
EDGE_JUMP = 0.01
_MARGIN = 12


def _depth_of(frame_or_depth, intrinsics: Intrinsics | None) -> tuple[np.ndarray, Intrinsics]:
    if isinstance(frame_or_depth, DepthFrame):
        intr = frame_or_depth.view.intrinsics if intrinsics is None else intrinsics
        return check_depth(frame_or_depth.depth, intr), intr
    if intrinsics is None:
        raise SensingError("a bare depth array needs its Intrinsics; got intrinsics=None")
    return check_depth(frame_or_depth, intrinsics), intrinsics


@lru_cache(maxsize=8)
def _ray_lengths(intr: Intrinsics) -> np.ndarray:
    """(H, W) length of each pixel's ray at unit z depth: range = z depth × this. Cached per
    camera (read-only); the same values as computing it afresh."""
    out = np.linalg.norm(_rays(intr), axis=-1)
    out.setflags(write=False)
    return out


def _check_crop(intr: Intrinsics) -> None:
    x, y, w, h = CROP_ROI
    if intr.width < x + w or intr.height < y + h:
        raise SensingError(
            f"crop roi {CROP_ROI} needs an image of at least {x + w}x{y + h}; camera is "
            f"{intr.width}x{intr.height}"
        )


def crop_source_pixels(flip: bool) -> tuple[np.ndarray, np.ndarray]:
    """(224,) source rows and (224,) source cols in the full image of each output row/col.

    Crop at :data:`CROP_ROI`, optional flip of both axes, then nearest resize with OpenCV's
    INTER_NEAREST rule ``src = floor(dst · 460 / 224)``.
    """
    x, y, w, h = CROP_ROI
    rr = np.floor(np.arange(EM_SIZE) * (h / EM_SIZE)).astype(np.int64)
    cc = np.floor(np.arange(EM_SIZE) * (w / EM_SIZE)).astype(np.int64)
    if flip:
        rr, cc = h - 1 - rr, w - 1 - cc
    return rr + y, cc + x


def _edge_aware_smooth(depth, valid, link_x, link_y, sigma: float) -> np.ndarray:
    """Gaussian-like smoothing of σ pixels that never crosses invalid pixels or depth edges.

    Explicit 4-neighbour diffusion with step 1/4 (variance 1/2 px² per axis per iteration) over
    the links that join two valid pixels on the same surface, so an object never bleeds into
    the table behind it; total variance σ² after 2σ² iterations.
    """
    z = depth.astype(np.float32)  # float32 keeps ~1e-7 m steps: ample for σ-smoothed depth
    cx = (link_x & valid[:, 1:] & valid[:, :-1]) * np.float32(0.25)
    cy = (link_y & valid[1:, :] & valid[:-1, :]) * np.float32(0.25)
    for _ in range(int(round(2 * sigma * sigma))):  # iterations over the image, not pixels
        fx = cx * np.diff(z, axis=1)
        fy = cy * np.diff(z, axis=0)
        z[:, :-1] += fx
        z[:, 1:] -= fx
        z[:-1, :] += fy
        z[1:, :] -= fy
    return z


def image_curvatures(depth, intrinsics: Intrinsics, sigma: float = 3.0):
    """Per-pixel mean and Gaussian curvature of the back-projected depth surface.

    The depth is smoothed by ``sigma`` pixels within each surface (edge-aware diffusion that
    stops at invalid pixels and at occluding edges, depth steps over ``EDGE_JUMP``), read as
    camera-frame points X(u, v) = z · ray(u, v), and the surface's fundamental forms come from
    central differences of z along the image axes (product rule on X); the normal faces the
    camera and the sign matches :func:`estimate_features` (convex seen from outside → positive).
    σ = 3 px keeps the sensor's quantisation steps from dominating while a 1.6 cm mug handle
    at 0.9 m (≈ 10 px) survives.
    Pixels within 2 px of an invalid pixel or of an occluding edge get 0 (the difference
    stencils would straddle it).

    Returns:
        ``(H, K)``: (h, w) float32 mean curvature (1/m) and Gaussian curvature (1/m²).
    """
    depth = check_depth(depth, intrinsics)
    valid = depth > 0
    jump_x = np.abs(np.diff(depth, axis=1)) > EDGE_JUMP
    jump_y = np.abs(np.diff(depth, axis=0)) > EDGE_JUMP
    z = _edge_aware_smooth(depth, valid, ~jump_x, ~jump_y, sigma).astype(np.float64)
    # X(u, v) = z · (ru(u), rv(v), 1): derivatives by the product rule on image-space z.
    ru = ((np.arange(intrinsics.width) - intrinsics.cx) / intrinsics.fx)[None, :]
    rv = ((np.arange(intrinsics.height) - intrinsics.cy) / intrinsics.fy)[:, None]
    fu, fv = 1.0 / intrinsics.fx, 1.0 / intrinsics.fy
    zv, zu = np.gradient(z)
    zuv, zuu = np.gradient(zu)
    zvv = np.gradient(zv, axis=0)
    Xu = (zu * ru + z * fu, zu * rv, zu)
    Xv = (zv * ru, zv * rv + z * fv, zv)
    Xuu = (zuu * ru + 2 * zu * fu, zuu * rv, zuu)
    Xvv = (zvv * ru, zvv * rv + 2 * zv * fv, zvv)
    Xuv = (zuv * ru + zv * fu, zuv * rv + zu * fv, zuv)
    n = (
        Xu[1] * Xv[2] - Xu[2] * Xv[1],
        Xu[2] * Xv[0] - Xu[0] * Xv[2],
        Xu[0] * Xv[1] - Xu[1] * Xv[0],
    )
    nn = np.sqrt(n[0] ** 2 + n[1] ** 2 + n[2] ** 2)
    # Unit normal facing the camera (n · X < 0); II with a minus so convex-from-outside > 0.
    s = np.where(n[0] * ru + n[1] * rv + n[2] > 0, -1.0, 1.0) / np.maximum(nn, 1e-300)

    def dot(a, b):
        return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]

    E, F, G = dot(Xu, Xu), dot(Xu, Xv), dot(Xv, Xv)
    L, M, N = (-s * dot(x, n) for x in (Xuu, Xuv, Xvv))
    det = E * G - F * F
    ok = valid & (det > 1e-30) & (nn > 0)
    jump = ~valid
    jump[:, 1:] |= jump_x
    jump[1:, :] |= jump_y
    ok &= ~ndimage.binary_dilation(jump, iterations=2)
    safe = np.where(ok, det, 1.0)
    H = np.where(ok, (E * N - 2 * F * M + G * L) / (2 * safe), 0.0)
    K = np.where(ok, (L * N - M * M) / safe, 0.0)
    return H.astype(np.float32), K.astype(np.float32)


def em_image(frame_or_depth, intrinsics: Intrinsics | None = None, flip: bool = False):
    """The EM's "colourised depth" input, (224, 224, 3) float32.

    The paper crops the middle 460×460 of the 640×480 depth image, down-samples it to 224×224
    and adds "two more channels ... corresponding to the mean and Gaussian curvatures". So the
    channels are (depth, H, K): the curvature channels carry the local shape that a VGG/ResNet
    trunk cannot easily derive from raw depth. Encoding, all with fixed constants so the
    values do not depend on the image:

    - crop :data:`CROP_ROI` (x = 90, y = 10, 460 × 460), nearest resize to 224 (as the
      original DDG PNGs; it never blends object and background depths);
    - channel 0: euclidean distance / 1.4 m in [0, 1] (the quantity of the DDG PNG);
    - channel 1: ``tanh(H · 0.02 m)``; channel 2: ``tanh(K · (0.02 m)²)``, where H and K come
      from :func:`image_curvatures` on the full-resolution image (σ = 2 px smoothing), so a
      2 cm radius sphere maps to tanh(1) ≈ 0.76;
    - invalid pixels are 0 in every channel.

    Args:
        frame_or_depth: a :class:`DepthFrame` or a (480, 640) z-depth array in metres.
        intrinsics: required with a bare array.
        flip: flip both image axes, as the original DDG images are stored.
    """
    depth, intr = _depth_of(frame_or_depth, intrinsics)
    _check_crop(intr)
    rr, cc = crop_source_pixels(flip)
    # Curvature only on the crop plus a margin wider than the smoothing and edge stencils.
    x, y, w, h = CROP_ROI
    x0, y0 = max(x - _MARGIN, 0), max(y - _MARGIN, 0)
    x1, y1 = min(x + w + _MARGIN, intr.width), min(y + h + _MARGIN, intr.height)
    sub = replace(intr, width=x1 - x0, height=y1 - y0, cx=intr.cx - x0, cy=intr.cy - y0)
    H, K = image_curvatures(depth[y0:y1, x0:x1], sub)
    rr, cc = rr - y0, cc - x0
    sel = np.ix_(rr, cc)
    depth = depth[y0:y1, x0:x1]
    rng_m = depth * _ray_lengths(sub)
    out = np.empty((EM_SIZE, EM_SIZE, 3), dtype=np.float32)
    out[..., 0] = np.clip(rng_m[sel] / DDG_MAX_RANGE, 0.0, 1.0)
    out[..., 1] = np.tanh(H[sel] * CURVATURE_SCALE)
    out[..., 2] = np.tanh(K[sel] * CURVATURE_SCALE**2)
    out[depth[sel] <= 0] = 0.0
    return out


def ddg_depth_png(frame_or_depth, intrinsics: Intrinsics | None = None) -> np.ndarray:
    """The original DDG 16-bit depth image (DESIGN.md §6), (224, 224) uint16.

    Euclidean distance image → crop roi(x=90, y=10, w=460, h=460) → flip both axes → 3×3
    median filter (edge pixels replicated, invalid zeros take part, as OpenCV's medianBlur) →
    nearest resize to 224 → ``round(distance / 1.4 m · 65535)`` (saturating at 65535), 0 invalid.
    The median's border replication is at the crop's edge (only PNG row 0 and column 0 see it).
    The median is taken only at the 224 × 224 pixels the resize keeps, from their 3 × 3
    neighbourhoods: the same values as filtering the whole crop (a median of 9 is one of them;
    tested), and with the cached ray lengths ~3x cheaper (47-51 → 11-17 ms a Carmine frame).
    """
    depth, intr = _depth_of(frame_or_depth, intrinsics)
    _check_crop(intr)
    x, y, w, h = CROP_ROI
    rows, cols = crop_source_pixels(flip=True)
    lengths = _ray_lengths(intr)
    nbr = []
    for dr in (-1, 0, 1):  # the 3 x 3 neighbourhood, the crop's edge replicated
        for dc in (-1, 0, 1):
            sel = np.ix_(np.clip(rows + dr, y, y + h - 1), np.clip(cols + dc, x, x + w - 1))
            nbr.append(depth[sel] * lengths[sel])
    small = np.partition(np.stack(nbr), 4, axis=0)[4]  # the median of the 9
    return np.clip(np.round(small / DDG_MAX_RANGE * 65535.0), 0, 65535).astype(np.uint16)


def ddg_depth_from_png(png, intrinsics: Intrinsics, kind: str = "z") -> np.ndarray:
    """Approximate inverse of :func:`ddg_depth_png`: (224, 224) float32 metres, 0 invalid.

    Each PNG pixel is read as the distance along the ray of the full-image pixel it was
    sampled from (:func:`crop_source_pixels` with ``flip=True``); ``kind="z"`` converts it to
    z-depth on that ray, ``kind="range"`` keeps the euclidean distance. Approximate: the
    quantisation step is 1.4 m / 65535 ≈ 21 µm, the median filter altered edges and fine
    detail, and distances over 1.4 m saturated.
    """
    png = np.asarray(png)
    if png.shape != (EM_SIZE, EM_SIZE) or png.dtype != np.uint16:
        raise SensingError(
            f"DDG depth PNG must be ({EM_SIZE}, {EM_SIZE}) uint16; got {png.shape} {png.dtype}"
        )
    if kind not in ("z", "range"):
        raise SensingError(f"kind must be 'z' or 'range'; got {kind!r}")
    _check_crop(intrinsics)
    dist = png.astype(np.float64) / 65535.0 * DDG_MAX_RANGE
    if kind == "z":
        rr, cc = crop_source_pixels(flip=True)
        dist = dist / _ray_lengths(intrinsics)[np.ix_(rr, cc)]
    return dist.astype(np.float32)


def write_ddg_png(path: str | Path, png: np.ndarray) -> None:
    """Write a (224, 224) uint16 DDG depth image as a 16-bit greyscale PNG (mode "I;16")."""
    png = np.asarray(png)
    if png.ndim != 2 or png.dtype != np.uint16:
        raise SensingError(f"a DDG PNG must be a 2-D uint16 array; got {png.shape} {png.dtype}")
    img = Image.fromarray(np.ascontiguousarray(png))  # uint16 → mode "I;16"
    if img.mode != "I;16":
        raise SensingError(f"pillow made mode {img.mode!r} from uint16; expected 'I;16'")
    img.save(Path(path), format="PNG")


def read_ddg_png(path: str | Path) -> np.ndarray:
    """Read a 16-bit greyscale DDG depth PNG → (H, W) uint16."""
    path = Path(path)
    try:
        with Image.open(path) as img:
            mode = img.mode
            arr = np.array(img)
    except (OSError, ValueError) as exc:
        raise SensingError(f"cannot read DDG depth PNG {path}: {exc}") from exc
    if mode not in ("I;16", "I;16B", "I;16L", "I") or arr.ndim != 2:
        raise SensingError(f"{path} is not a 16-bit greyscale PNG (mode {mode}, shape {arr.shape})")
    if arr.min(initial=0) < 0 or arr.max(initial=0) > 65535:
        raise SensingError(f"{path} has values outside 0..65535")
    return arr.astype(np.uint16)


def ddg_grid_intrinsics(intrinsics: Intrinsics) -> Intrinsics:
    """Pinhole intrinsics of a DDG PNG's 224×224 grid once it is flipped back (both axes).

    The PNG samples the 460×460 crop every s = 460/224 px (nearest), so after undoing the flip
    its pixel c sits at full-image column ≈ x0 + w − 1 − (223 − c)·s: a pinhole with f/s and a
    shifted principal point (the floor of the nearest resize moves rays by < 1 source pixel).
    """
    _check_crop(intrinsics)
    x, y, w, h = CROP_ROI
    s = w / EM_SIZE
    return replace(
        intrinsics,
        width=EM_SIZE,
        height=EM_SIZE,
        fx=intrinsics.fx / s,
        fy=intrinsics.fy / (h / EM_SIZE),
        cx=(intrinsics.cx - (x + w - 1 - (EM_SIZE - 1) * s)) / s,
        cy=(intrinsics.cy - (y + h - 1 - (EM_SIZE - 1) * (h / EM_SIZE))) / (h / EM_SIZE),
    )


def em_image_from_ddg(png, intrinsics: Intrinsics, sigma: float = 1.5) -> np.ndarray:
    """The EM input computed from a stored DDG depth PNG alone, (224, 224, 3) float32.

    The original data set keeps only these PNGs per grasp (DESIGN.md §6), so the EM's input is
    defined on them: channel 0 is the PNG's distance / 1.4 m, channels 1–2 are tanh(H·0.02 m)
    and tanh(K·(0.02 m)²) from :func:`image_curvatures` on the PNG's own 224 grid (σ = 1.5 grid
    px ≈ the 3 source px of :func:`em_image`), in the PNG's (flipped) orientation. A flip of
    both axes is a rotation about the optical axis, so H and K keep their signs.
    """
    png = np.asarray(png)
    if png.shape != (EM_SIZE, EM_SIZE) or png.dtype != np.uint16:
        raise SensingError(
            f"DDG depth PNG must be ({EM_SIZE}, {EM_SIZE}) uint16; got {png.shape} {png.dtype}"
        )
    grid = ddg_grid_intrinsics(intrinsics)
    z = ddg_depth_from_png(png, intrinsics, kind="z")[::-1, ::-1]
    H, K = image_curvatures(np.ascontiguousarray(z), grid, sigma=sigma)
    out = np.empty((EM_SIZE, EM_SIZE, 3), dtype=np.float32)
    out[..., 0] = png.astype(np.float32) / 65535.0
    out[..., 1] = np.tanh(H[::-1, ::-1] * CURVATURE_SCALE)
    out[..., 2] = np.tanh(K[::-1, ::-1] * CURVATURE_SCALE**2)
    out[png == 0] = 0.0
    return out
