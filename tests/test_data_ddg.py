"""The original DDG layout: the reflected view frame, export → import round trip, bad folders."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from ddg.data import (
    Dataset,
    DatasetWriter,
    ddg_view_matrix,
    export_ddg,
    from_ddg_view,
    import_ddg,
    to_ddg_view,
)
from ddg.data._ddg_files import GRASP_DTYPE, read_ddg_scene
from ddg.data._synthetic import synthetic_scene
from ddg.errors import DatasetError
from ddg.geometry import quat_to_matrix, random_quaternions

unit = st.floats(-1.0, 1.0, allow_nan=False)


@settings(max_examples=50, deadline=None)
@given(gx=unit, gy=unit, gz=st.floats(-0.9, 0.9), seed=st.integers(0, 2**31))
def test_view_frame_round_trip_and_reflection(gx, gy, gz, seed):
    if np.hypot(gx, gy) < 0.1:
        return
    rng = np.random.default_rng(seed)
    gaze = np.array([[gx, gy, gz]])
    V = ddg_view_matrix(gaze)[0]
    assert np.linalg.det(V) == pytest.approx(-1.0)
    np.testing.assert_allclose(V @ V.T, np.eye(3), atol=1e-12)
    traj = np.concatenate(
        [
            rng.normal(size=(1, 10, 3)),
            random_quaternions(rng, 10)[None],
            rng.uniform(0, 1, (1, 10, 20)),
        ],
        axis=2,
    )
    cam = rng.normal(size=(1, 3))
    view = to_ddg_view(traj, gaze, cam)
    np.testing.assert_allclose(view[0, :, :3], (traj[0, :, :3] - cam) @ V.T, atol=1e-12)
    # the stored quaternion is of −V·R, a proper rotation
    np.testing.assert_allclose(
        quat_to_matrix(view[0, :, 3:7]), -(V @ quat_to_matrix(traj[0, :, 3:7])), atol=1e-9
    )
    back = from_ddg_view(view, gaze, cam)
    np.testing.assert_allclose(back[..., :3], traj[..., :3], atol=1e-12)
    np.testing.assert_allclose(
        quat_to_matrix(back[..., 3:7]), quat_to_matrix(traj[..., 3:7]), atol=1e-9
    )


@pytest.fixture(scope="session")
def native(tmp_path_factory):
    root = tmp_path_factory.mktemp("ddg") / "native"
    w = DatasetWriter(root, orphan_age_s=0)
    for i in (0, 40, 250):
        w.write_scene(**synthetic_scene(i, n_grasps=6))
    w.close()
    return root


@pytest.fixture(scope="session")
def exported(native, tmp_path_factory):
    dst = tmp_path_factory.mktemp("ddg") / "orig"
    report = export_ddg(native, dst)
    assert (report.scenes, report.grasps) == (3, 18)
    return dst


def test_export_writes_the_exact_byte_layout(exported):
    folders = sorted((exported / "allData").glob("*/*/*"))
    assert len(folders) == 3
    f = folders[0]
    raw = (f / "data.bin").read_bytes()
    assert len(raw) == 6 * 285 * 4
    meta = (f / "graspData.data").read_bytes()
    assert int.from_bytes(meta[:4], "little") == 6 and len(meta) == 4 + 6 * 40
    rec = np.frombuffer(meta[4:], GRASP_DTYPE)
    assert set(rec["waypoint_count"].tolist()) == {10}
    data = np.frombuffer(raw, "<f4").reshape(6, 285)
    assert set(data[:, 0].tolist()) <= {1.0, 0.0, -1.0}
    np.testing.assert_array_equal(np.argmax(data[:, 5:15], axis=1), rec["grasp_type"])
    np.testing.assert_allclose(np.linalg.norm(rec["gaze"], axis=1), 1.0, atol=1e-6)
    assert sorted(p.name for p in (f / "images").iterdir()) == [f"{k}.png" for k in range(6)]


def test_native_to_ddg_to_native_keeps_what_the_format_holds(native, exported, tmp_path):
    report = import_ddg(exported, tmp_path / "back")
    assert (report.scenes, report.grasps, report.skipped) == (3, 18, [])
    a, b = Dataset.open(native), Dataset.open(tmp_path / "back")
    cols = [
        "scene_id",
        "object_id",
        "split",
        "class",
        "grasp_type",
        "view_id",
        "gm_rank",
        "outcome",
        "likelihood",
        "drift_t_lift",
        "drift_r_lift",
        "drift_t_hold",
        "drift_r_hold",
    ]
    order = "scene_id, gm_rank"
    assert (
        a.grasps(columns=cols, order_by=order).to_pylist()
        == b.grasps(columns=cols, order_by=order).to_pylist()
    )
    ca = a.grasps("outcome = 'collided'", columns=["cause"]).column(0).to_pylist()
    assert set(ca) <= {"collided_table"}
    for sid in a.scenes(columns=["scene_id"]).column(0).to_pylist():
        sa, sb = a.scene_arrays(sid), b.scene_arrays(sid)
        ga = a.grasps(f"scene_id = '{sid}'", columns=["view_id"], order_by="gm_rank")
        np.testing.assert_allclose(
            sb["traj_world"][:, :, :3], sa["traj_world"][:, :, :3], atol=2e-6
        )
        np.testing.assert_allclose(sb["traj_world"][:, :, 7:], sa["traj_world"][:, :, 7:])
        Ra = quat_to_matrix(sa["traj_world"][:, :, 3:7].astype(np.float64))
        Rb = quat_to_matrix(sb["traj_world"][:, :, 3:7].astype(np.float64))
        np.testing.assert_allclose(Ra, Rb, atol=2e-6)
        va = {v.view_id: (v, d) for v, d in zip(sa["views"], sa["depth"], strict=True)}
        for vb, db in zip(sb["views"], sb["depth"], strict=True):
            v, d = va[vb.view_id]
            np.testing.assert_array_equal(db, d)  # PNG is the stored encoding, bit for bit
            np.testing.assert_allclose(vb.gaze, v.gaze, atol=1e-6)
            np.testing.assert_allclose(vb.position, v.position, atol=1e-6)
        assert {v.view_id for v in sb["views"]} == set(ga.column(0).to_pylist())


def _copy(exported, tmp_path):
    import shutil

    dst = tmp_path / "orig"
    shutil.copytree(exported, dst)
    folders = sorted((dst / "allData").glob("*/*/*"))
    return dst, folders


@pytest.mark.parametrize("damage", ["size", "count", "records"])
def test_bad_scene_folders_give_one_error_naming_them_or_are_skipped(exported, tmp_path, damage):
    dst, folders = _copy(exported, tmp_path)
    bad = folders[1]
    if damage == "size":
        with open(bad / "data.bin", "ab") as f:
            f.write(b"\0" * 8)
        msg = "multiple of 285"
    elif damage == "count":
        meta = bytearray((bad / "graspData.data").read_bytes())
        meta[:4] = (7).to_bytes(4, "little")
        (bad / "graspData.data").write_bytes(bytes(meta) + bytes(40))
        msg = "data.bin holds 6 grasps but graspData.data counts 7"
    else:
        meta = (bad / "graspData.data").read_bytes()
        (bad / "graspData.data").write_bytes(meta + bytes(6 * 2))  # 42-byte records fit neither
        msg = r"holds 252 bytes of records; expected 6 × 40 = 240 \(with likelihood\) or 6 × 36"
    with pytest.raises(DatasetError, match=msg) as err:
        read_ddg_scene(bad)
    assert str(bad) in str(err.value)
    with pytest.raises(DatasetError, match=msg):
        import_ddg(dst, tmp_path / "strict")
    report = import_ddg(dst, tmp_path / "lenient", skip_bad=True)
    assert report.scenes == 2 and [s for s, _ in report.skipped] == [str(bad)]
    assert Dataset.open(tmp_path / "lenient").count_scenes() == 2


def _drop_likelihood(folder):
    from ddg.data._ddg_files import GRASP_DTYPE

    meta = (folder / "graspData.data").read_bytes()
    rec = np.frombuffer(meta[4:], GRASP_DTYPE)
    names = [n for n in GRASP_DTYPE.names if n != "likelihood"]
    short = np.zeros(len(rec), [d for d in GRASP_DTYPE.descr if d[0] != "likelihood"])
    for n in names:
        short[n] = rec[n]
    (folder / "graspData.data").write_bytes(meta[:4] + short.tobytes())
    return rec


def test_records_without_likelihood_are_read_and_the_layout_is_reported(exported, tmp_path):
    dst, folders = _copy(exported, tmp_path)
    rec = _drop_likelihood(folders[0])
    scene = read_ddg_scene(folders[0])
    assert scene.record_layout == "36-byte records (without likelihood)"
    assert np.isnan(scene.grasps["likelihood"]).all()
    np.testing.assert_array_equal(scene.grasps["cam_pos"], rec["cam_pos"])
    report = import_ddg(dst, tmp_path / "store")
    assert report.layouts == {"36-byte records (without likelihood)": 1,
                              "40-byte records (with likelihood)": 2}  # fmt: skip
    assert report.scenes == 3 and report.skipped == []


def test_a_missing_image_or_type_mismatch_is_noted_not_refused(exported, tmp_path):
    dst, folders = _copy(exported, tmp_path)
    (folders[1] / "images" / "3.png").unlink()
    scene = read_ddg_scene(folders[1])
    assert scene.missing_images == (3,) and not scene.images[3].any()
    report = import_ddg(dst, tmp_path / "store")
    assert report.scenes == 3
    assert [(f, n.split(";")[0]) for f, n in report.notes] == [
        (str(folders[1]), "1 images missing (first: images/3.png)")
    ]
