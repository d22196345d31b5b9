"""Evaluation metrics: the numpy probe and KNN-MSE on known data, then on real runs."""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np
import pytest

from graspsrl.srl import TrainResult, evaluate
from graspsrl.srl.evaluate import knn_mse, probe_r2, r2_score, ridge_fit, ridge_predict

KEYS = ("psnr", "mse", "probe_r2_target", "probe_r2_gripper", "knn_mse", "fm_mse")


def test_ridge_probe_recovers_a_linear_map_and_not_noise() -> None:
    rng = np.random.default_rng(0)
    w = rng.normal(size=(16, 3))
    z_fit, z_test = rng.normal(size=(400, 16)), rng.normal(size=(200, 16))
    y_fit = z_fit @ w + 0.01 * rng.normal(size=(400, 3))
    y_test = z_test @ w
    assert probe_r2(z_fit, y_fit, z_test, y_test) > 0.999
    fit = ridge_fit(z_fit, y_fit)
    assert fit["lambda"] <= 1.0  # leave-one-out picks weak shrinkage for clean data
    noise_fit, noise_test = rng.normal(size=(400, 3)), rng.normal(size=(200, 3))
    assert probe_r2(z_fit, noise_fit, z_test, noise_test) < 0.05
    # constant features (a collapsed latent) do not break the fit: prediction = fit mean
    flat = ridge_fit(np.ones((50, 4)), np.arange(50.0)[:, None])
    assert np.allclose(ridge_predict(flat, np.ones((3, 4))), 24.5)


def test_r2_is_variance_weighted() -> None:
    y = np.array([[0.0, 0.0], [1.0, 0.0], [2.0, 0.0], [3.0, 0.0]])
    y_hat = y.copy()
    y_hat[:, 1] = 1.0  # a column without variance, mispredicted by 1
    assert r2_score(y, y_hat) == pytest.approx(1 - 4 / 5)
    assert math.isnan(r2_score(np.zeros((3, 2)), np.zeros((3, 2))))


def test_knn_mse_measures_ground_truth_neighbourhoods() -> None:
    rng = np.random.default_rng(1)
    truth = rng.uniform(size=(300, 6))
    good = knn_mse(truth * 10.0, truth)  # latent = scaled ground truth
    shuffled = knn_mse(rng.permutation(truth) * 10.0, truth)
    assert good < 0.25 * shuffled
    two = np.array([[0.0], [0.0], [1.0], [1.0], [5.0], [5.0]])
    assert knn_mse(two, np.array([[0.0], [0.0], [1.0], [1.0], [5.0], [5.0]]), k=1) == 0.0


@pytest.mark.parametrize("name", ["ae", "fm_ae", "fm"])
def test_evaluate_a_run(
    name: str, srl_run: Callable[[str], TrainResult], tiny_dataset: str
) -> None:
    run = srl_run(name)
    m = evaluate(run.run_dir, tiny_dataset, device="cpu", max_frames=24)
    assert set(KEYS) <= set(m)
    assert m["protocol"].startswith("run split") and m["test_episodes"] == 2
    assert m["model"] == name and m["level"] == "L3" and m["step"] == 16
    assert 5 < m["frames"] <= 24 and m["fit_frames"] == 24
    if name == "fm":
        assert m["psnr"] is None and m["mse"] is None
    else:
        assert 0 < m["mse"] < 4 and m["psnr"] == pytest.approx(10 * math.log10(4 / m["mse"]))
    if name.startswith("fm"):
        assert m["fm_mse"] >= 0 and m["transitions"] > 0
    else:
        assert m["fm_mse"] is None and m["fm_rel_mse"] is None
    assert m["knn_mse"] > 0
    for key in ("probe_r2_target", "probe_r2_gripper"):
        assert m[key] is None or m[key] <= 1.0
    if name == "ae":
        assert evaluate(run.run_dir, tiny_dataset, device="cpu", max_frames=24) == m


def test_probes_fitted_on_another_dataset(
    srl_run: Callable[[str], TrainResult], tiny_dataset: str, other_dataset: str
) -> None:
    """``fit_data``: the run's own dataset fits on its training episodes (the default split,
    the same probes); a foreign one is scored on all its episodes, fitted on the run's
    training frames, and the same ridge fit done by hand gives the same R²."""
    from graspsrl.errors import ConfigError
    from graspsrl.srl.checkpoint import load_model
    from graspsrl.srl.data import episode_indices, load_all, open_source
    from graspsrl.srl.train import level_dataset

    run = srl_run("ae").run_dir
    base = evaluate(run, tiny_dataset, device="cpu", max_frames=24)
    own = evaluate(run, tiny_dataset, device="cpu", max_frames=24, fit_data=tiny_dataset)
    assert own["protocol"] == "fit: the run's training episodes | test: the run's held-out episodes"
    for key in ("probe_r2_target", "probe_r2_gripper", "probe_err_target_cm", "knn_mse", "mse"):
        assert own[key] == base[key]
    assert base["fit_source"] is None and own["fit_source"]["num_episodes"] == 8

    m = evaluate(run, other_dataset, device="cpu", max_frames=24, fit_data=tiny_dataset)
    assert m["protocol"].endswith("test: all episodes of the evaluated dataset")
    assert m["test_episodes"] == 3 and m["fit_frames"] == 24

    model, info, _ = load_model(run)

    def frames(url: str, episodes: list[int], n: int) -> tuple[np.ndarray, np.ndarray]:
        from graspsrl.srl.data import evenly_spaced

        ds = level_dataset(open_source(url), "L3", "frames", episodes)
        zs, ys = [], []
        for b in load_all(ds, evenly_spaced(len(ds), n), 32):  # type: ignore[arg-type]
            zs.append(model.encode(b.x).detach().double().numpy())
            ys.append(b.target_pos.double().numpy())
        return np.concatenate(zs), np.concatenate(ys)

    zf, yf = frames(tiny_dataset, info.split["train"], 24)
    zt, yt = frames(other_dataset, episode_indices(open_source(other_dataset)), 24)
    assert m["frames"] == len(zt)
    assert m["probe_r2_target"] == pytest.approx(probe_r2(zf, yf, zt, yt), abs=1e-9)

    with pytest.raises(ConfigError, match="is the evaluated dataset itself"):
        evaluate(run, other_dataset, device="cpu", max_frames=24, fit_data=other_dataset)
