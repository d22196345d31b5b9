"""examples/sb3_sac_latent.py: SB3's SAC on the frozen-encoder latent env, at tiny scale."""

from __future__ import annotations

import importlib.util
import math
from pathlib import Path

EXAMPLE = Path(__file__).resolve().parents[2] / "examples" / "sb3_sac_latent.py"


def test_sb3_sac_example_runs_and_logs_finite_rewards(encoder_run: Path, tmp_path: Path) -> None:
    importlib.import_module("stable_baselines3")  # the examples extra (CI installs it)
    spec = importlib.util.spec_from_file_location("sb3_sac_latent", EXAMPLE)
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    out = tmp_path / "sac"
    summary = module.main(
        ["--run", str(encoder_run), "--steps", "120", "--learning-starts", "40", "--out", str(out)]
    )
    assert summary["episodes"] >= 1
    assert math.isfinite(summary["mean_return"])
    assert -0.05 * 15 - 1e-6 <= summary["mean_return"] <= 1.0
    assert (out / "sac.zip").is_file() and (out / "monitor.csv").is_file()
