"""The README's main job, end to end, small: every stage's artifact and the summary."""

from __future__ import annotations

import json
import subprocess
import sys

from graspsrl.datasets import open_dataset


def test_pipeline_tiny_end_to_end(tmp_path):
    out = tmp_path / "demo"
    job = tmp_path / "job.yaml"  # the main job's budget, shrunk: its replay needs no warmup
    job.write_text("rl: {warmup: 16, batch_size: 16}\n")
    args = [
        sys.executable, "-m", "graspsrl", "pipeline", "--preset", "tiny", "--out", str(out),
        "--episodes", "4", "--srl-steps", "6", "--rl-steps", "40", "--eval-episodes", "2",
        "--config", str(job), "--json",
    ]  # fmt: skip
    res = subprocess.run(args, capture_output=True, text=True, timeout=900)
    assert res.returncode == 0, res.stderr[-2000:]
    summary = json.loads(res.stdout)
    assert summary["collect"]["episodes"] == 4
    assert summary["srl"]["steps"] == 6 and summary["rl"]["steps"] == 40
    assert summary["eval"]["actor"]["episodes"] == 2
    assert 0.0 <= summary["eval"]["scripted"]["success_rate"] <= 1.0
    # the reference: the same RL on an untrained encoder, tested on the same bins, paired
    assert summary["random"]["steps"] == 40 and summary["eval"]["random"]["episodes"] == 2
    paired = summary["eval"]["learned_minus_random"]
    rates = summary["eval"]["actor"]["success_rate"], summary["eval"]["random"]["success_rate"]
    assert paired["bins"] == 2 and paired["difference"] == round(rates[0] - rates[1], 4)
    apart = summary["eval"]["actor"]["ci95"][0] > summary["eval"]["random"]["ci95"][1]
    assert summary["eval"]["apart"] is apart
    random_cfg = json.loads((out / "rl_random" / "config.json").read_text())
    assert random_cfg["encoder"]["kind"] == "random" and random_cfg["prefill"] is not None
    # the file's settings over the main job's budget, in both runs' resolved configs
    for run in ("rl", "rl_random"):
        rl = json.loads((out / run / "config.json").read_text())["rl"]
        assert rl["warmup"] == 16 and rl["batch_size"] == 16 and rl["bc_weight"] == 10.0
    # every artifact is there and readable through its stage's reader
    assert open_dataset(out / "data").levels == ("L3",)
    assert (out / "srl" / "checkpoint.safetensors").is_file()
    assert (out / "rl" / "config.json").is_file()
    rec = open_dataset(out / "rl" / "episodes")  # the recorded evaluation episodes
    assert len(rec.episodes) == 2
    assert summary["export"]["frames"] == sum(e.length for e in rec.episodes)
    assert json.loads((out / "summary.json").read_text())["export"]["episodes"] == 2
    # an existing DIR is refused without --resume, with one line
    again = subprocess.run(args, capture_output=True, text=True, timeout=120)
    assert again.returncode == 2 and "already exists" in again.stderr


def test_the_main_jobs_stage_settings_come_from_a_file_over_its_budget(tmp_path, bad_input):
    import pytest

    from graspsrl.errors import ConfigError
    from graspsrl.pipeline import MAIN_JOB, PipelineConfig
    from graspsrl.rl import rl_config

    cfg = PipelineConfig(overrides={"rl": {"bc_weight": 3.0, "actor_hidden": [32, 32]}})
    rl = cfg.stage("rl", rl_config("tiny"))
    assert rl.bc_weight == 3.0 and rl.actor_hidden == (32, 32)
    assert cfg.test_episodes == MAIN_JOB["tiny"]["eval_episodes"]
    assert PipelineConfig(eval_episodes=7).test_episodes == 7
    with pytest.raises(ConfigError, match="unknown config key 'rl.bc_wieght'.*bc_weight"):
        PipelineConfig(overrides={"rl": {"bc_wieght": 3.0}}).stage("rl", rl_config("tiny"))
    with pytest.raises(ConfigError, match="unknown pipeline config section 'eval'"):
        PipelineConfig(overrides={"eval": {}})
    bad = tmp_path / "job.yaml"
    bad.write_text("rl: {steps: [1\n")
    line = bad_input(["pipeline", "--out", str(tmp_path / "x"), "--config", str(bad)])
    assert "cannot parse config file" in line and "line 2, column 1" in line
    line = bad_input(["pipeline", "--out", str(tmp_path / "x"), "--config", str(tmp_path / "no")])
    assert "config file not found" in line
    assert not (tmp_path / "x").exists()  # refused before anything was made
