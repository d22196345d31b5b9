"""Hand-written helpers against the well-kept libraries that do the same (issue 11 item 5).

The helpers stay (no runtime dependency on statsmodels or scikit-learn); these tests pin
them to the libraries' answers (both are in the ``dev`` extra, which CI installs).
"""

from __future__ import annotations

import importlib

import numpy as np
import pytest

from graspsrl.core.stats import wilson_interval
from graspsrl.srl.evaluate import RIDGE_GRID, knn_mse, r2_score, ridge_fit, ridge_predict


@pytest.mark.parametrize(("successes", "trials"), [(0, 1), (1, 1), (3, 10), (50, 100), (7, 400)])
def test_wilson_interval_is_statsmodels_wilson(successes: int, trials: int) -> None:
    proportion = importlib.import_module("statsmodels.stats.proportion")
    lo, hi = proportion.proportion_confint(successes, trials, alpha=0.05, method="wilson")
    assert wilson_interval(successes, trials) == pytest.approx((lo, hi), abs=1e-6)


def _linear_data(seed: int) -> tuple[np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed)
    z = rng.normal(size=(120, 9)) * rng.uniform(0.1, 5.0, size=9) + rng.normal(size=9)
    y = z @ rng.normal(size=(9, 3)) + rng.normal(scale=2.0, size=(120, 3)) + 4.0
    return z, y


@pytest.mark.parametrize("lam", [1e-3, 1.0, 100.0])
def test_ridge_at_a_fixed_lambda_is_sklearn_ridge_on_standardised_features(lam: float) -> None:
    linear = importlib.import_module("sklearn.linear_model")
    preprocessing = importlib.import_module("sklearn.preprocessing")
    z, y = _linear_data(0)
    fit = ridge_fit(z, y, lambdas=(lam,))
    scaler = preprocessing.StandardScaler().fit(z)  # population std, as ridge_fit
    ref = linear.Ridge(alpha=lam, fit_intercept=True).fit(scaler.transform(z), y)
    z_new = _linear_data(1)[0]
    expected = ref.predict(scaler.transform(z_new))
    assert ridge_predict(fit, z_new) == pytest.approx(expected, rel=1e-6, abs=1e-6)


def test_ridge_lambda_is_sklearn_leave_one_out_choice() -> None:
    linear = importlib.import_module("sklearn.linear_model")
    preprocessing = importlib.import_module("sklearn.preprocessing")
    for seed in range(4):
        z, y = _linear_data(seed)
        z[:, :4] = z[:, :4] @ np.full((4, 4), 0.5) + 1e-2 * z[:, :4]  # collinear: λ matters
        zs = preprocessing.StandardScaler().fit_transform(z)
        ref = linear.RidgeCV(alphas=RIDGE_GRID, fit_intercept=True).fit(zs, y)
        assert ridge_fit(z, y)["lambda"] == pytest.approx(ref.alpha_)


def test_r2_score_is_sklearn_variance_weighted_r2() -> None:
    metrics = importlib.import_module("sklearn.metrics")
    rng = np.random.default_rng(3)
    y = rng.normal(size=(50, 3)) * np.array([1.0, 10.0, 0.1])
    y_hat = y + rng.normal(size=y.shape)
    expected = metrics.r2_score(y, y_hat, multioutput="variance_weighted")
    assert r2_score(y, y_hat) == pytest.approx(expected, rel=1e-12)


@pytest.mark.parametrize("k", [1, 5])
def test_knn_mse_is_sklearn_nearest_neighbours(k: int) -> None:
    neighbors = importlib.import_module("sklearn.neighbors")
    rng = np.random.default_rng(4)
    z = rng.normal(size=(80, 6)).astype(np.float32)
    truth = rng.normal(size=(80, 2))
    nn = neighbors.NearestNeighbors(n_neighbors=k + 1).fit(z.astype(np.float64))
    idx = nn.kneighbors(z.astype(np.float64), return_distance=False)[:, 1:]  # self first
    expected = float(((truth[idx] - truth[:, None, :]) ** 2).sum(-1).mean())
    assert knn_mse(z, truth, k=k) == pytest.approx(expected, rel=1e-12)
