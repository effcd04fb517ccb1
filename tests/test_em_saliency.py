"""EM saliency: the pose and joint gradient points the way the EM's score rises (a small step
along it raises the score, a step against it lowers it), and the occlusion map is each cell's
score drop, on the shipped EMs and the bundled demo store's grasps."""

from __future__ import annotations

import numpy as np
import pytest

from ddg.data import Dataset
from ddg.em import grasp_saliency, move_grasp, occlusion_map
from ddg.em._store_source import store_view_input
from ddg.errors import ConfigError
from ddg.record._extras import load_ranker
from ddg_viz._defaults import DEMO_DATA

CKPT = "ddg/em/checkpoints"
needs_demo = pytest.mark.skipif(
    not (DEMO_DATA / "meta" / "info.json").is_file(), reason=f"no demo store at {DEMO_DATA}"
)


def _cases(n_scenes: int = 3, per_scene: int = 4):
    ds = Dataset.open(DEMO_DATA)
    for sid in ds.scenes(columns=["scene_id"]).column(0).to_pylist()[:n_scenes]:
        a = ds.scene_arrays(sid)
        rows = ds.grasps(f"scene_id = '{sid}'", columns=["grasp_type", "view_id"]).to_pylist()
        view_ids = [v.view_id for v in a["views"]]
        for i in np.linspace(0, len(rows) - 1, per_scene).round().astype(int):
            k = view_ids.index(rows[i]["view_id"])
            yield a, k, a["traj_cam"][i].astype(np.float64), int(rows[i]["grasp_type"])
    ds.close()


def _score(ranker, view, w, t):
    return float(ranker.score(view, w[None], np.array([t]))[0])


@needs_demo
@pytest.mark.parametrize("name", ["emg", "em1_lite"])
def test_a_step_along_the_gradient_raises_the_score_and_against_it_lowers_it(name):
    ranker = load_ranker(f"{CKPT}/{name}.safetensors", "dlr2")
    checked = 0
    for arrays, k, w, t in _cases():
        view = store_view_input(ranker, arrays, k)
        sal = grasp_saliency(ranker.objective(view), w, t)
        assert sal.score == pytest.approx(_score(ranker, view, w, t), abs=1e-5)
        g = np.concatenate([sal.d_translation, sal.d_rotation, sal.d_joints])
        if np.linalg.norm(g) < 1e-3 or not 0.02 < sal.score < 0.98:
            continue  # a flat or saturated spot: no direction to check
        for part in ("translation", "rotation", "joints"):
            d = {
                "translation": (sal.d_translation, None, None),
                "rotation": (None, sal.d_rotation, None),
                "joints": (None, None, sal.d_joints),
            }[part]
            norm = np.sqrt(sum(float(np.sum(v**2)) for v in d if v is not None))
            if norm < 1e-3:
                continue
            eps = 1e-3 / norm  # a first-order step: ~1e-3 change in p
            up = move_grasp(w, *(None if v is None else eps * v for v in d))
            down = move_grasp(w, *(None if v is None else -eps * v for v in d))
            s_up, s_down = _score(ranker, view, up, t), _score(ranker, view, down, t)
            assert s_up > sal.score > s_down, (name, part, s_down, sal.score, s_up)
            checked += 1
    assert checked >= 9, f"only {checked} directions were checkable"


def test_move_grasp_is_a_rigid_motion_about_the_last_wrist():
    rng = np.random.default_rng(0)
    w = np.zeros((10, 27))
    w[:, :3] = rng.normal(0, 0.1, (10, 3))
    q = rng.normal(size=(10, 4))
    w[:, 3:7] = q / np.linalg.norm(q, axis=1, keepdims=True)
    w[:, 7:] = rng.uniform(0, 1, (10, 20))
    m = move_grasp(w, t=[0.01, 0, 0], omega=[0, 0, 0.2], dq=np.full(20, 0.05))
    assert np.allclose(m[-1, :3], w[-1, :3] + [0.01, 0, 0])  # the centre only translates
    d0 = np.linalg.norm(w[:, :3] - w[-1, :3], axis=1)
    d1 = np.linalg.norm(m[:, :3] - m[-1, :3], axis=1)
    assert np.allclose(d0, d1)  # distances kept
    assert np.allclose(np.linalg.norm(m[:, 3:7], axis=1), 1.0)
    assert np.allclose(m[:, 7:], w[:, 7:] + 0.05)
    assert np.allclose(move_grasp(w), w)
    with pytest.raises(ConfigError, match="expected"):
        move_grasp(np.zeros((10, 5)))


@needs_demo
@pytest.mark.parametrize("name", ["emg", "em1_lite"])
def test_the_occlusion_map_is_each_cells_score_drop(name):
    from ddg.em import EMGInput

    ranker = load_ranker(f"{CKPT}/{name}.safetensors", "dlr2")
    arrays, k, w, t = next(_cases(1, 1))
    view = store_view_input(ranker, arrays, k)
    m = occlusion_map(ranker, view, w, t, cell=32, grid=4)
    assert m.score == pytest.approx(_score(ranker, view, w, t), abs=1e-5)
    finite = np.isfinite(m.drop)
    assert finite.sum() >= 3
    r, c = np.argwhere(finite)[0]
    if name == "emg":  # the cell's value is the score without its points
        assert m.space == "camera" and m.drop.shape == (4, 4)
        keep = m.point_cell != r * 4 + c
        again = _score(ranker, EMGInput(view.cloud_world[keep], view.T_world_cam,
                                        view.intrinsics), w, t)  # fmt: skip
        assert m.drop[r, c] == pytest.approx(m.score - again, abs=1e-5)
        assert m.point_values().shape == (len(view.cloud_world),)
    else:  # the cell's value is the score with its pixels set to the image's mean
        assert m.space == "em_image" and m.drop.shape == (7, 7) and finite.all()
        img = np.array(view, np.float32)
        r, c = 3, 4
        img[r * 32 : (r + 1) * 32, c * 32 : (c + 1) * 32] = img.reshape(-1, 3).mean(0)
        assert m.drop[r, c] == pytest.approx(m.score - _score(ranker, img, w, t), abs=1e-5)
