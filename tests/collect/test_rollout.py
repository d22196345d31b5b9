"""rollout(): statistics of a policy run, and the ``graspsrl rollout`` command."""

from __future__ import annotations

import json

import pytest

from graspsrl.collect import rollout, wilson_interval, world_config
from graspsrl.errors import ConfigError


def test_wilson_interval_known_values():
    lo, hi = wilson_interval(0, 10)
    assert lo == 0.0 and hi == pytest.approx(3.8415 / 13.8415, abs=1e-4)
    lo, hi = wilson_interval(15, 100)
    assert lo == pytest.approx(0.0931, abs=5e-4) and hi == pytest.approx(0.2328, abs=5e-4)
    lo, hi = wilson_interval(300, 300)
    assert hi == 1.0 and lo == pytest.approx(0.98736, abs=1e-4)


def test_rollout_stats_are_consistent():
    stats = rollout(world_config("tiny"), episodes=2, seed=0)
    assert stats.episodes == 2 and 0 <= stats.successes <= 2
    assert stats.success_rate == stats.successes / 2
    lo, hi = stats.ci95
    assert lo <= stats.success_rate <= hi
    assert 1.0 <= stats.mean_length <= 15.0
    assert stats.steps_per_s > 0 and stats.respawns >= 1
    again = rollout(world_config("tiny"), episodes=2, seed=0)
    assert again.successes == stats.successes and again.mean_length == stats.mean_length


def test_rollout_rejects_bad_arguments():
    with pytest.raises(ConfigError, match="episodes"):
        rollout(world_config("tiny"), episodes=0)
    with pytest.raises(ConfigError, match="unknown policy"):
        rollout(world_config("tiny"), episodes=1, policy="random")


def _run_cli(args: list[str]) -> None:
    """The ``rollout`` command alone, on a fresh app (the full app imports every stage)."""
    import typer

    from graspsrl.cli.rollout import register

    app = typer.Typer()
    app.callback()(lambda: None)  # a group, as in the real app, so "rollout" is a subcommand
    register(app)
    app(args=args, standalone_mode=False)


def test_cli_rollout_json(capsys):
    _run_cli(
        [
            "rollout",
            "--policy",
            "scripted",
            "--episodes",
            "2",
            "--split",
            "test",
            "--preset",
            "tiny",
            "--json",
        ]
    )
    out = json.loads(capsys.readouterr().out)
    assert {"success_rate", "ci95", "episodes", "mean_length", "steps_per_s"} <= set(out)
    assert out["episodes"] == 2 and len(out["ci95"]) == 2
    assert out["ci95"][0] <= out["success_rate"] <= out["ci95"][1]


def test_cli_rollout_bad_split_is_a_config_error():
    with pytest.raises(ConfigError, match="split") as err:
        _run_cli(["rollout", "--episodes", "1", "--split", "val", "--preset", "tiny"])
    assert "\n" not in str(err.value) and err.value.exit_code == 2
