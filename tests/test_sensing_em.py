"""EM image encoding and the original DDG 16-bit depth PNG of ddg.sensing."""

from __future__ import annotations

import numpy as np
import pytest
import trimesh

from ddg.errors import SensingError
from ddg.sensing import (
    CARMINE_1_09,
    DDG_MAX_RANGE,
    OBJECT_LABEL,
    TABLE_LABEL,
    DepthRenderer,
    crop_source_pixels,
    ddg_depth_from_png,
    ddg_depth_png,
    em_image,
    image_curvatures,
    read_ddg_png,
    sample_views,
    table_mesh,
    write_ddg_png,
)

Q = DDG_MAX_RANGE / 65535  # one PNG step, metres


def ray_norms() -> np.ndarray:
    return np.linalg.norm(CARMINE_1_09.ray_directions(), axis=-1)


def affine_range_depth() -> tuple[np.ndarray, np.ndarray]:
    """z-depth whose euclidean range is affine in (row, col): the 3×3 median leaves it intact."""
    v, u = np.mgrid[0:480, 0:640]
    rng_m = 0.5 + 0.0007 * u + 0.0003 * v
    return (rng_m / ray_norms()).astype(np.float32), rng_m


@pytest.fixture(scope="module")
def mug_frame():
    body = trimesh.creation.cylinder(radius=0.04, height=0.1)
    body.apply_translation((0, 0, 0.05))
    r = DepthRenderer([(table_mesh(), TABLE_LABEL), (body, OBJECT_LABEL)])
    return r.render(sample_views(1, (0, 0, 0.05), 1)[0], rng=1)


def test_ddg_png_round_trips_within_quantisation_and_the_crop_is_flipped():
    depth, rng_m = affine_range_depth()
    png = ddg_depth_png(depth, CARMINE_1_09)
    assert png.shape == (224, 224) and png.dtype == np.uint16
    rr, cc = crop_source_pixels(flip=True)
    expect = rng_m[np.ix_(rr, cc)]
    back = ddg_depth_from_png(png, CARMINE_1_09, kind="range")
    # Row 0 and column 0 come from the crop's edge, where the median replicates the border.
    np.testing.assert_allclose(back[1:, 1:], expect[1:, 1:], atol=Q)
    z = ddg_depth_from_png(png, CARMINE_1_09)
    np.testing.assert_allclose(z[1:, 1:], depth[np.ix_(rr, cc)][1:, 1:], atol=Q)
    # Flipped on both axes: PNG (0, 0) is the crop's bottom-right pixel (row 469, col 549).
    assert (rr[0], cc[0], rr[-1], cc[-1]) == (469, 549, 12, 92)  # flip, then nearest
    assert png[1, 1] == round(rng_m[467, 547] / DDG_MAX_RANGE * 65535)


def test_ddg_png_pattern_lands_in_the_opposite_corner():
    depth = np.zeros((480, 640), np.float32)
    depth[10:60, 90:140] = 0.8  # top-left corner of the crop
    png = ddg_depth_png(depth, CARMINE_1_09)
    rows, cols = np.nonzero(png)
    assert rows.min() > 190 and cols.min() > 190 and rows.max() == cols.max() == 223
    expect = 0.8 * ray_norms()[10:60, 90:140] / DDG_MAX_RANGE * 65535
    assert expect.min() - 1 <= png[png > 0].min() and png.max() <= expect.max() + 1
    assert png[:150].max() == 0 and png[:, :150].max() == 0


def test_ddg_png_median_at_the_kept_pixels_equals_filtering_the_whole_crop():
    from scipy import ndimage

    rng = np.random.default_rng(3)
    depth = rng.uniform(0.4, 1.3, (480, 640)).astype(np.float32)
    depth[rng.random(depth.shape) < 0.3] = 0.0  # holes take part in the median
    depth[:, 300:] = np.round(depth[:, 300:] * 10) / 10  # ties
    x, y, w, h = (90, 10, 460, 460)
    dist = (depth * ray_norms())[y : y + h, x : x + w][::-1, ::-1]
    full = ndimage.median_filter(dist, size=3, mode="nearest")
    rr = np.floor(np.arange(224) * (h / 224)).astype(int)
    cc = np.floor(np.arange(224) * (w / 224)).astype(int)
    expect = np.clip(np.round(full[np.ix_(rr, cc)] / DDG_MAX_RANGE * 65535), 0, 65535)
    assert np.array_equal(ddg_depth_png(depth, CARMINE_1_09), expect.astype(np.uint16))


def test_png_file_round_trip(tmp_path):
    depth, _ = affine_range_depth()
    png = ddg_depth_png(depth, CARMINE_1_09)
    path = tmp_path / "0.png"
    write_ddg_png(path, png)
    assert np.array_equal(read_ddg_png(path), png)
    from PIL import Image

    assert Image.open(path).mode.startswith("I")


def test_png_bad_input_raises():
    with pytest.raises(SensingError, match="uint16"):
        ddg_depth_from_png(np.zeros((224, 224), np.float32), CARMINE_1_09)
    with pytest.raises(SensingError, match="shape"):
        ddg_depth_png(np.zeros((100, 100), np.float32), CARMINE_1_09)


def test_read_png_of_a_non_image_raises(tmp_path):
    bad = tmp_path / "x.png"
    bad.write_bytes(b"not a png")
    with pytest.raises(SensingError, match="cannot read"):
        read_ddg_png(bad)


def test_em_image_is_224x224x3_finite_and_bounded(mug_frame):
    em = em_image(mug_frame)
    assert em.shape == (224, 224, 3) and em.dtype == np.float32
    assert np.all(np.isfinite(em))
    assert em[..., 0].min() >= 0 and em[..., 0].max() <= 1
    assert np.all(np.abs(em[..., 1:]) <= 1)
    rr, cc = crop_source_pixels(flip=False)
    invalid = mug_frame.depth[np.ix_(rr, cc)] == 0
    assert np.all(em[invalid] == 0)
    np.testing.assert_array_equal(em, em_image(mug_frame.depth, CARMINE_1_09))
    flipped = em_image(mug_frame, flip=True)
    fr, fc = crop_source_pixels(flip=True)
    rng_m = mug_frame.depth * ray_norms()
    np.testing.assert_allclose(flipped[..., 0], rng_m[np.ix_(fr, fc)] / DDG_MAX_RANGE, rtol=1e-6)


def test_em_curvature_channel_sees_the_convex_cylinder(mug_frame):
    H, K = image_curvatures(mug_frame.depth, CARMINE_1_09)
    side = (mug_frame.labels == OBJECT_LABEL) & (H != 0)
    table = (mug_frame.labels == TABLE_LABEL) & (H != 0)
    assert np.median(H[side]) > 5.0  # cylinder r = 4 cm: H = 12.5 1/m on the side
    assert abs(np.median(H[table])) < 1.0 and abs(np.median(K[table])) < 5.0


def test_em_image_needs_intrinsics_for_a_bare_array():
    with pytest.raises(SensingError, match="Intrinsics"):
        em_image(np.zeros((480, 640), np.float32))


def test_em_image_from_the_ddg_png_measures_a_sphere():
    import trimesh

    from ddg.sensing import (
        DepthRenderer,
        View,
        crop_source_pixels,
        ddg_depth_png,
        em_image_from_ddg,
        look_at,
        table_mesh,
    )

    r = 0.05
    ball = trimesh.creation.icosphere(subdivisions=5, radius=r)
    ball.apply_translation([0, 0, r])
    frame = DepthRenderer([(table_mesh(), 0), (ball, 1)]).render(
        View(look_at(np.array([0.3, 0.0, 0.45]), np.array([0.0, 0.0, r]))), noise=False
    )
    img = em_image_from_ddg(ddg_depth_png(frame), frame.view.intrinsics)
    rr, cc = crop_source_pixels(flip=True)
    on_ball = (frame.labels[np.ix_(rr, cc)] == 1) & (img[..., 1] != 0)
    assert on_ball.sum() > 1000
    # A sphere seen from outside: H = 1/r, K = 1/r², encoded as tanh(H·0.02), tanh(K·0.02²).
    assert np.median(img[..., 1][on_ball]) == pytest.approx(np.tanh(0.02 / r), abs=0.02)
    assert np.median(img[..., 2][on_ball]) == pytest.approx(np.tanh((0.02 / r) ** 2), abs=0.02)
    assert np.all(img[ddg_depth_png(frame) == 0] == 0)
