import numpy as np
import pytest
from sklearn.svm import SVR

from gsp_drake.kinematics import ForwardKinematics, Workspace, inverse_kinematics, sample_poses
from gsp_drake.kinematics.initializers import (
    MlpInitializer,
    MlpParameters,
    SvrInitializer,
    SvrParameters,
    load_or_train,
    shipped_path,
    training_data,
)

SMALL_SVR = SvrParameters(samples=300, C=100.0, gamma=0.02, epsilon=1e-2)
SMALL_MLP = MlpParameters(samples=400, max_iter=300)


@pytest.fixture(scope="module")
def small_svr(other_geometry):
    return SvrInitializer.train(other_geometry, parameters=SMALL_SVR, seed=3)


def test_fused_svr_equals_scikit_learn(other_geometry, small_svr):
    X, Y = training_data(other_geometry, Workspace(), SMALL_SVR.samples, 3)
    Xs = (X - X.mean(0)) / X.std(0)
    Ys = (Y - Y.mean(0)) / Y.std(0)
    p, q = sample_poses(other_geometry, Workspace(), 50, np.random.default_rng(9))
    r = inverse_kinematics(other_geometry, p, q)
    xs = (r - X.mean(0)) / X.std(0)
    expected = np.column_stack([
        SVR(kernel="rbf", gamma=SMALL_SVR.gamma, C=SMALL_SVR.C, epsilon=SMALL_SVR.epsilon)
        .fit(Xs, Ys[:, k]).predict(xs) for k in range(8)]) * Y.std(0) + Y.mean(0)
    np.testing.assert_allclose(small_svr.guess(r), expected, atol=1e-9)
    np.testing.assert_allclose(small_svr.guess(r[4]), expected[4], atol=1e-9)
    assert small_svr.info["support_vectors"] <= SMALL_SVR.samples


def test_save_load_round_trip(tmp_path, other_geometry, small_svr):
    path = tmp_path / "svr.npz"
    small_svr.save(path)
    loaded = SvrInitializer.load(path, other_geometry)
    r = np.tile(other_geometry.home_leg_lengths, (3, 1)) + 0.01 * np.arange(3)[:, None]
    np.testing.assert_array_equal(loaded.guess(r), small_svr.guess(r))
    # The file is plain arrays: it loads without pickle.
    with np.load(path, allow_pickle=False) as data:
        assert all(data[k].dtype != object for k in data.files)
    mlp = MlpInitializer.train(other_geometry, parameters=SMALL_MLP, seed=1)
    mlp.save(tmp_path / "mlp.npz")
    np.testing.assert_array_equal(MlpInitializer.load(tmp_path / "mlp.npz").guess(r),
                                  mlp.guess(r))
    fk = ForwardKinematics(other_geometry, loaded)
    p = other_geometry.home_position + [0.01, 0.02, -0.01]
    result = fk.solve(inverse_kinematics(other_geometry, p, [1, 0, 0, 0]))
    assert result.converged
    np.testing.assert_allclose(result.position, p, atol=1e-9)


def test_geometry_mismatch_is_refused(tmp_path, geometry, other_geometry, small_svr):
    path = tmp_path / "svr.npz"
    small_svr.save(path)
    with pytest.raises(ValueError, match="trained for the geometry"):
        SvrInitializer.load(path, geometry)
    with pytest.raises(ValueError, match="trained for the geometry"):
        ForwardKinematics(geometry, small_svr)
    with pytest.raises(ValueError, match="holds a svr initializer"):
        MlpInitializer.load(path)


def test_malformed_initializer_files(tmp_path):
    garbage = tmp_path / "garbage.npz"
    garbage.write_bytes(b"not a zip file")
    with pytest.raises(ValueError, match="cannot read the initializer file"):
        SvrInitializer.load(garbage)
    pickled = tmp_path / "pickled.npz"
    np.savez(pickled, format_version=np.array(1), kind=np.array("svr"),
             evil=np.array([object()], dtype=object))
    with pytest.raises(ValueError, match="cannot read the initializer file"):
        SvrInitializer.load(pickled)
    partial = tmp_path / "partial.npz"
    np.savez(partial, format_version=np.array(1), kind=np.array("svr"))
    with pytest.raises(ValueError, match="malformed"):
        SvrInitializer.load(partial)


def test_first_use_trains_and_caches(tmp_path, monkeypatch, other_geometry):
    monkeypatch.setenv("GSP_DRAKE_CACHE", str(tmp_path))
    import gsp_drake.kinematics.initializers as module

    monkeypatch.setattr(module, "SvrParameters", lambda: SMALL_SVR)
    first = load_or_train("svr", other_geometry)
    cached = list(tmp_path.glob("svr-*.npz"))
    assert len(cached) == 1 and other_geometry.fingerprint() in cached[0].name
    again = load_or_train("svr", other_geometry)
    r = other_geometry.home_leg_lengths
    np.testing.assert_array_equal(again.guess(r), first.guess(r))


def test_default_initializers_are_shipped_for_the_default_geometry(geometry):
    for kind in ("svr", "mlp"):
        loaded = {"svr": SvrInitializer, "mlp": MlpInitializer}[kind].load(shipped_path(kind))
        assert loaded.geometry == geometry
        assert loaded.workspace == Workspace()


def test_default_svr_parameters_are_the_cross_validated_choice():
    import json

    from gsp_drake.resources import model_file

    table = json.loads(model_file("initializers/svr_cross_validation.json").read_text())
    best, defaults = table["best"], SvrParameters()
    assert (best["gamma"], best["C"], best["epsilon"]) == (defaults.gamma, defaults.C,
                                                           defaults.epsilon)
    assert table["samples"] == defaults.samples
    assert best["cv_rms_position_mm"] == min(
        row["cv_rms_position_mm"] for row in table["table"]
        if row["expected_training_seconds"] <= 60.0)
    shipped = SvrInitializer.load(shipped_path("svr"))
    assert shipped.info["parameters"] == {"gamma": defaults.gamma, "C": defaults.C,
                                          "epsilon": defaults.epsilon,
                                          "samples": defaults.samples}
