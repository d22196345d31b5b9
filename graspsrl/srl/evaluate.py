"""Judge a trained SRL run on held-out episodes by more than its reconstructions.

Metrics (``evaluate(run, data)``; keys of the returned dict and of ``srl eval --json``):

* ``mse`` — per-value mean squared reconstruction error on the [-1, 1] scale;
  ``psnr = 10·log10(2² / mse)`` dB (peak-to-peak 2) from the pooled MSE. ``None`` for ``fm``.
* ``probe_r2_target`` / ``probe_r2_gripper`` — linear probe: ridge regression (closed form,
  numpy) from the latent mean to the ground-truth target / gripper position (3,) in m,
  fitted on the *fit* episodes and scored on the *test* episodes. R² is variance weighted,
  ``1 − Σ‖y − ŷ‖² / Σ‖y − ȳ‖²`` over the three coordinates (the fraction of position
  variance explained); the ridge strength is picked on the fit set by exact
  leave-one-out error over a log grid, features standardised by the fit set.
* ``probe_err_target_cm`` / ``probe_err_gripper_cm`` — the same probes' error as a
  distance: the root mean squared Euclidean error ``sqrt(mean ‖y − ŷ‖²)`` on the test
  episodes, in centimetres.
* ``knn_mse`` — for every test frame, the mean squared ground-truth distance (m²) to its
  k = 5 nearest test frames in latent space (Euclidean), ground truth being
  ``(gripper xyz, target xyz)``; averaged over test frames (Lesort et al.'s KNN-MSE).
* ``fm_mse`` — forward models only: mean over samples and latents of
  ``(f_ω(z_t, state_t, a_t) − z_t+1)²`` on test transitions, encoder in eval mode;
  ``fm_rel_mse`` divides it by the mean latent variance (1 ≈ no better than the mean, so
  a collapsed encoder cannot look good).

Episodes: when ``data`` is the run's own dataset, *test* = the run's held-out episodes
and *fit* = its training episodes; on any other dataset (say the test-object split) its
episodes are split in halves (seeded) into fit and test. Frames are subsampled evenly to
at most ``max_frames`` per side.

``fit_data`` fits the probes on another dataset's frames instead: the run's training
episodes when it is the run's own dataset, all its episodes otherwise; *test* is then every
episode of ``data`` (its held-out ones when ``data`` is the run's own dataset). On a
test-object split of ~100 episodes the halves leave the ridge probe a few hundred frames for
256 latents; fitted on the training data's frames it reads the latent with up to
``max_frames`` of them, the usual protocol of a linear probe (fit on train, score on test).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import torch

from graspsrl.core.device import resolve_device
from graspsrl.errors import ConfigError
from graspsrl.srl.checkpoint import load_model
from graspsrl.srl.data import (
    DatasetLike,
    describe_source,
    episode_indices,
    evenly_spaced,
    load_all,
    open_source,
    same_source,
    split_episodes,
)
from graspsrl.srl.models import SRLModel
from graspsrl.srl.train import level_dataset

KNN_K = 5
RIDGE_GRID = tuple(10.0**e for e in range(-3, 5))
PSNR_PEAK = 2.0


def ridge_fit(
    z: np.ndarray, y: np.ndarray, lambdas: tuple[float, ...] = RIDGE_GRID
) -> dict[str, Any]:
    """Ridge from (N,D) features to (N,K) targets, λ by exact leave-one-out error.

    Features are standardised (fit mean/std; constant features stay 0), targets
    centred; returns ``{"mean", "std", "y_mean", "w" (D,K), "lambda"}``.
    """
    mean, std = z.mean(0), z.std(0)
    std = np.where(std > 1e-8, std, 1.0)
    zs = (z - mean) / std
    y_mean = y.mean(0)
    yc = y - y_mean
    u, s, vt = np.linalg.svd(zs, full_matrices=False)
    uty = u.T @ yc  # (r, K)
    best: tuple[float, float] | None = None
    n = z.shape[0]
    for lam in lambdas:
        shrink = s**2 / (s**2 + lam)  # (r,)
        fitted = u @ (shrink[:, None] * uty)
        hat = (u**2 @ shrink) + 1.0 / n  # leverage incl. the intercept
        loo = ((yc - fitted) / np.maximum(1.0 - hat, 1e-6)[:, None]) ** 2
        err = float(loo.sum())
        if best is None or err < best[0]:
            best = (err, lam)
    assert best is not None
    lam = best[1]
    w = vt.T @ ((s / (s**2 + lam))[:, None] * uty)
    return {"mean": mean, "std": std, "y_mean": y_mean, "w": w, "lambda": lam}


def ridge_predict(fit: dict[str, Any], z: np.ndarray) -> np.ndarray:
    return ((z - fit["mean"]) / fit["std"]) @ fit["w"] + fit["y_mean"]  # type: ignore[no-any-return]


def r2_score(y: np.ndarray, y_hat: np.ndarray) -> float:
    """Variance-weighted R² over the columns of (N,K) ``y``."""
    ss_res = float(((y - y_hat) ** 2).sum())
    ss_tot = float(((y - y.mean(0)) ** 2).sum())
    return 1.0 - ss_res / ss_tot if ss_tot > 0 else float("nan")


def probe_r2(z_fit: np.ndarray, y_fit: np.ndarray, z_test: np.ndarray, y_test: np.ndarray) -> float:
    """Held-out R² of a ridge probe fitted on (z_fit, y_fit)."""
    return r2_score(y_test, ridge_predict(ridge_fit(z_fit, y_fit), z_test))


def probe_error_cm(
    z_fit: np.ndarray, y_fit: np.ndarray, z_test: np.ndarray, y_test: np.ndarray
) -> float:
    """Held-out RMS Euclidean error [cm] of the ridge probe of positions ``y`` [m]."""
    y_hat = ridge_predict(ridge_fit(z_fit, y_fit), z_test)
    return float(np.sqrt(((y_test - y_hat) ** 2).sum(axis=1).mean()) * 100.0)


def knn_mse(z: np.ndarray, truth: np.ndarray, k: int = KNN_K) -> float:
    """Mean squared ground-truth distance to the k nearest latent neighbours (self excluded)."""
    n = z.shape[0]
    if n <= k:
        return float("nan")
    zt = torch.from_numpy(z.astype(np.float64))
    dist = torch.cdist(zt, zt)
    dist.fill_diagonal_(float("inf"))
    idx = dist.topk(k, largest=False).indices.numpy()  # (N, k)
    diff = truth[idx] - truth[:, None, :]  # (N, k, G)
    return float((diff**2).sum(-1).mean())


def _finite(v: float) -> float | None:
    return v if math.isfinite(v) else None


@torch.no_grad()
def _encode_frames(
    model: SRLModel,
    dataset: Any,
    indices: list[int],
    batch_size: int,
    device: torch.device,
    recon: bool,
) -> dict[str, Any]:
    zs, grip, targ = [], [], []
    sq_sum, values = 0.0, 0
    for batch in load_all(dataset, indices, batch_size):
        x = batch.x.to(device)
        z = model.encode(x)
        zs.append(z.cpu().double().numpy())
        grip.append(batch.gripper_pos.double().numpy())
        targ.append(batch.target_pos.double().numpy())
        if recon:
            x_hat = model.reconstruct(x)
            if x_hat is not None:
                sq_sum += float((x_hat - x).double().pow(2).sum())
                values += x.numel()
    return {
        "z": np.concatenate(zs),
        "gripper": np.concatenate(grip),
        "target": np.concatenate(targ),
        "mse": sq_sum / values if values else None,
    }


@torch.no_grad()
def _forward_error(
    model: SRLModel, dataset: Any, indices: list[int], batch_size: int, device: torch.device
) -> tuple[float, float]:
    """(fm_mse, fm_rel_mse) on transitions ``indices``."""
    errs, targets = [], []
    for batch in load_all(dataset, indices, batch_size):
        assert batch.action is not None and batch.x_next is not None
        z = model.encode(batch.x.to(device))
        pred = model.predict_next(z, batch.state.to(device), batch.action.to(device))
        assert pred is not None
        target = model.encode(batch.x_next.to(device))
        errs.append((pred - target).double().pow(2).cpu().numpy())
        targets.append(target.double().cpu().numpy())
    err, tgt = np.concatenate(errs), np.concatenate(targets)
    fm = float(err.mean())
    var = float(tgt.var(0).mean())
    return fm, (fm / var if var > 0 else float("nan"))


def _is_own(source: dict[str, Any], info_dataset: dict[str, Any], split: dict[str, Any]) -> bool:
    """Whether ``source`` is the dataset the run trained on (and held episodes out of)."""
    return same_source(source, info_dataset) and bool(split.get("val"))


def _episodes(
    ds: DatasetLike, data: Any, info_dataset: dict[str, Any], split: dict[str, list[int]], seed: int
) -> tuple[list[int], list[int], str]:
    if _is_own(describe_source(data, ds), info_dataset, split):
        return split["train"], split["val"], "run split (fit: train episodes, test: held-out)"
    fit, test = split_episodes(episode_indices(ds), 0.5, seed)
    return fit, test, "episode halves of a foreign dataset (fit | test)"


def _fit_elsewhere(
    ds: DatasetLike,
    data: Any,
    fit_ds: DatasetLike,
    fit_data: Any,
    info_dataset: dict[str, Any],
    split: dict[str, list[int]],
) -> tuple[list[int], list[int], str]:
    """(fit episodes of ``fit_ds``, test episodes of ``ds``, protocol) for ``fit_data``."""

    def own(source: dict[str, Any]) -> bool:
        return _is_own(source, info_dataset, split)

    src, fit_src = describe_source(data, ds), describe_source(fit_data, fit_ds)
    if same_source(src, fit_src) and not own(src):
        raise ConfigError(
            f"--fit-data {fit_data} is the evaluated dataset itself: the probe would be scored "
            "on the frames it was fitted on (leave --fit-data out to split its episodes)"
        )
    if own(fit_src):
        fit, fit_text = split["train"], "the run's training episodes"
    else:
        fit, fit_text = (
            episode_indices(fit_ds),
            f"all {len(fit_ds.episodes)} episodes of --fit-data",
        )
    if own(src):
        test, test_text = split["val"], "the run's held-out episodes"
    else:
        test, test_text = episode_indices(ds), "all episodes of the evaluated dataset"
    return fit, test, f"fit: {fit_text} | test: {test_text}"


def evaluate(
    run: str | Path,
    data: str | Path | DatasetLike,
    *,
    max_frames: int = 2000,
    batch_size: int = 32,
    device: str = "auto",
    fit_data: str | Path | DatasetLike | None = None,
    on_frames: Callable[[int, int], None] | None = None,
) -> dict[str, Any]:
    """Metrics of ``run``'s latest checkpoint on ``data`` (see the module docstring);
    ``fit_data``: the dataset whose frames fit the probes (default: ``data``'s own).
    ``on_frames(done, total)`` as the test, fit (and transition) frames are encoded."""
    dev = resolve_device(device)
    model, info, step = load_model(run, device=dev)
    ds = open_source(data)
    cfg = info.config
    if fit_data is None:
        fit_ds = ds
        fit_eps, test_eps, protocol = _episodes(ds, data, info.dataset, info.split, cfg.seed)
    else:
        fit_ds = open_source(fit_data)
        fit_eps, test_eps, protocol = _fit_elsewhere(
            ds, data, fit_ds, fit_data, info.dataset, info.split
        )
    frames_test = level_dataset(ds, cfg.level, "frames", test_eps)
    frames_fit = level_dataset(fit_ds, cfg.level, "frames", fit_eps)
    idx_test = evenly_spaced(len(frames_test), max_frames)  # type: ignore[arg-type]
    idx_fit = evenly_spaced(len(frames_fit), max_frames)  # type: ignore[arg-type]
    total = len(idx_test) + len(idx_fit) + (len(idx_test) if model.uses_transitions else 0)

    def tick(done: int) -> None:
        if on_frames is not None:
            on_frames(done, total)

    test = _encode_frames(model, frames_test, idx_test, batch_size, dev, recon=True)
    tick(len(idx_test))
    fit = _encode_frames(model, frames_fit, idx_fit, batch_size, dev, recon=False)
    tick(len(idx_test) + len(idx_fit))

    mse = test["mse"]
    result: dict[str, Any] = {
        "psnr": None if mse is None else 10.0 * math.log10(PSNR_PEAK**2 / max(mse, 1e-12)),
        "mse": mse,
        "probe_r2_target": _finite(probe_r2(fit["z"], fit["target"], test["z"], test["target"])),
        "probe_r2_gripper": _finite(probe_r2(fit["z"], fit["gripper"], test["z"], test["gripper"])),
        "probe_err_target_cm": _finite(
            probe_error_cm(fit["z"], fit["target"], test["z"], test["target"])
        ),
        "probe_err_gripper_cm": _finite(
            probe_error_cm(fit["z"], fit["gripper"], test["z"], test["gripper"])
        ),
        "knn_mse": _finite(
            knn_mse(test["z"], np.concatenate((test["gripper"], test["target"]), 1))
        ),
        "fm_mse": None,
        "fm_rel_mse": None,
        "latent_std": float(test["z"].std(0).mean()),
    }
    n_trans = 0
    if model.uses_transitions:
        trans = level_dataset(ds, cfg.level, "transitions", test_eps)
        idx = evenly_spaced(len(trans), max_frames)  # type: ignore[arg-type]
        fm, rel = _forward_error(model, trans, idx, batch_size, dev)
        result["fm_mse"], result["fm_rel_mse"] = fm, _finite(rel)
        n_trans = len(idx)
        tick(total)
    result.update(
        {
            "model": cfg.model,
            "level": cfg.level,
            "step": step,
            "frames": len(idx_test),
            "fit_frames": len(idx_fit),
            "fit_source": None if fit_data is None else describe_source(fit_data, fit_ds),
            "transitions": n_trans,
            "test_episodes": len(test_eps),
            "protocol": protocol,
        }
    )
    return result
