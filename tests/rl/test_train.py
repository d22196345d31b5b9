"""End to end on the tiny world: robots → replay → learner, checkpoints, resume, eval, plot, CLI."""

from __future__ import annotations

import dataclasses
import json
import shutil
from pathlib import Path

import numpy as np
import pytest

from graspsrl.cli.main import main
from graspsrl.errors import ArtifactError, ConfigError
from graspsrl.rl import Backend, Replay, RLConfig, new_run, rl_config, train
from graspsrl.rl.run import CHECKPOINT_DIR, METRICS_FILE, REPLAY_DIR, STATE_FILE
from graspsrl.rl.use.evaluate import evaluate
from graspsrl.rl.use.plot import eval_curve, plot_runs
from tests.worlds import LIGHT_SET, light_world

WORLD = light_world()
"""The light world (:mod:`tests.worlds`): what these runs check is the loop, not the bin."""


def small_config(**changes: object) -> RLConfig:
    base = dataclasses.replace(
        rl_config("tiny"),
        robots=2,
        steps=40,
        warmup=32,
        eval_every_attempts=3,
        eval_trials=1,
        log_every=10,
        checkpoint_every=20,
    )
    return dataclasses.replace(base, **changes)


def rows(run: Path, event: str) -> list[dict[str, object]]:
    lines = (run / METRICS_FILE).read_text().splitlines()
    return [r for r in map(json.loads, lines) if r["event"] == event]


@pytest.fixture(scope="module")
def serial_run(encoder_run: Path, tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("rl") / "run"
    train(new_run(small_config(), encoder_run, world=WORLD, backend=Backend("inline")), out)
    return out


def test_serial_run_fills_the_replay_with_the_robots_episodes(serial_run: Path) -> None:
    ckpt = serial_run / CHECKPOINT_DIR
    state = json.loads((ckpt / STATE_FILE).read_text())
    replay = Replay.load_any(ckpt / REPLAY_DIR)
    assert state["step"] == 40
    assert sum(state["attempts"]) == state["episodes"] > 0
    batch = replay.sample(4096)
    assert batch.latent.shape[1] == 256 and bool(batch.latent.isfinite().all())
    assert float(batch.action.abs().max()) <= 1.0
    # Every step costs 0.05; a success adds 1 on the terminal (discount 0) step only.
    rewards = sorted({round(float(r), 4) for r in batch.reward})
    assert set(rewards) <= {-0.05, 0.95}
    assert bool((batch.discount[batch.reward > 0] == 0).all())
    # One terminal transition per episode: every episode's last step has discount 0.
    assert int((replay.arrays()["discount"] == 0).sum()) == state["episodes"]
    # The learner never ran ahead of the data: updates <= ratio × (transitions − warm-up).
    assert state["step"] <= 1.0 * (replay.inserted - 32)


def test_serial_run_logs_learner_and_protocol_rows(serial_run: Path) -> None:
    learner = rows(serial_run, "learner")
    assert [r["step"] for r in learner] == [10, 20, 30, 40]
    for r in learner:
        assert np.isfinite(r["critic_loss"]) and np.isfinite(r["q"])
    evals = rows(serial_run, "eval")
    assert evals, "robots evaluate every 3 attempts"
    for r in evals:
        assert r["trials"] == 1 and r["attempt"] % 3 == 0
        assert 0.0 <= r["mean_success_rate"] <= 1.0
    steps, rates = eval_curve(serial_run)
    assert len(steps) == len(evals) and np.all(np.diff(steps) >= 0)
    minutes, same = eval_curve(serial_run, x="time")  # the wall-clock axis, in minutes
    assert np.allclose(minutes, [r["time_s"] / 60 for r in evals]) and np.all(np.diff(minutes) >= 0)
    assert np.array_equal(same, rates) and minutes[-1] > 0
    with pytest.raises(ConfigError, match="unknown x axis 'hours'"):
        eval_curve(serial_run, x="hours")


def test_resume_extends_the_run_without_duplicate_rows(
    serial_run: Path, encoder_run: Path, tmp_path: Path
) -> None:
    with pytest.raises(ArtifactError, match="--resume"):
        train(
            new_run(small_config(), encoder_run, world=WORLD, backend=Backend("inline")), serial_run
        )
    run = tmp_path / "resumed"
    shutil.copytree(serial_run, run)
    result = train(
        new_run(small_config(steps=60), encoder_run, world=WORLD, backend=Backend("inline")),
        run,
        resume=True,
    )
    assert result.steps == 60
    state = json.loads((run / CHECKPOINT_DIR / STATE_FILE).read_text())
    assert state["generation"] == 1 and state["step"] == 60
    assert [r["step"] for r in rows(run, "learner")] == [10, 20, 30, 40, 50, 60]


def test_same_seed_same_run(encoder_run: Path, tmp_path: Path) -> None:
    cfg = small_config(steps=4, warmup=16, eval_trials=0)
    for name in ("a", "b"):
        train(new_run(cfg, encoder_run, world=WORLD, backend=Backend("inline")), tmp_path / name)
    a, b = (Replay.load_any(tmp_path / n / CHECKPOINT_DIR / REPLAY_DIR) for n in ("a", "b"))
    assert len(a) == len(b)
    for key in ("latent", "action", "reward", "next_state"):
        np.testing.assert_array_equal(a.arrays()[key], b.arrays()[key])


def test_bad_runs_are_refused(encoder_run: Path, tmp_path: Path) -> None:
    with pytest.raises(ConfigError, match="trained on L3, not L2"):
        train(new_run(small_config(level="L2"), encoder_run, world=WORLD), tmp_path / "x")
    with pytest.raises(ConfigError, match="'frozen' needs --encoder"):
        train(new_run(small_config(), None, world=WORLD), tmp_path / "y")
    with pytest.raises(ConfigError, match="unknown backend"):
        train(new_run(small_config(), encoder_run, backend=Backend("threads")), tmp_path / "z")
    with pytest.raises(ArtifactError, match="not an SRL run"):
        train(new_run(small_config(), tmp_path, world=WORLD), tmp_path / "w")


def test_evaluate_actor_and_scripted_on_test_objects(serial_run: Path) -> None:
    actor = evaluate(serial_run, episodes=2)
    assert actor.policy == "actor" and actor.learner_step == 40
    assert actor.stats.episodes == 2 and 0.0 <= actor.stats.success_rate <= 1.0
    lo, hi = actor.stats.ci95
    assert 0.0 <= lo <= actor.stats.success_rate <= hi <= 1.0
    scripted = evaluate(serial_run, episodes=2, policy="scripted")
    assert scripted.learner_step == 0 and scripted.stats.mean_length <= 7
    with pytest.raises(ConfigError, match="unknown policy"):
        evaluate(serial_run, episodes=1, policy="random")


def test_plot_draws_several_runs(serial_run: Path, tmp_path: Path) -> None:
    from PIL import Image

    path = plot_runs([serial_run, serial_run], tmp_path / "curve.png", baseline=0.15)
    image = np.asarray(Image.open(path).convert("RGB"))
    assert image.shape == (600, 960, 3)
    assert (image != 255).any(axis=2).mean() > 0.01  # axes, curves and legend were drawn
    with pytest.raises(ArtifactError, match="png"):
        plot_runs([serial_run], tmp_path / "curve.jpg")


def test_cli_train_with_robot_processes_then_eval_and_plot(
    encoder_run: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    run = tmp_path / "cli_run"
    config = tmp_path / "rl.json"
    config.write_text(json.dumps({"warmup": 16, "eval_every_attempts": 2, "eval_trials": 1}))
    argv = ["rl", "train", "--encoder", str(encoder_run), "--level", "L3", "--algo", "ddpg",
            *LIGHT_SET]  # fmt: skip
    main([*argv, "--out", str(run), "--robots", "2", "--steps", "8", "--config", str(config)])
    saved = json.loads((run / "config.json").read_text())
    assert saved["rl"]["algo"] == "ddpg" and saved["rl"]["robots"] == 2
    assert json.loads((run / CHECKPOINT_DIR / STATE_FILE).read_text())["step"] == 8
    capsys.readouterr()
    main(["rl", "eval", str(run), "--episodes", "1", "--json"])
    result = json.loads(capsys.readouterr().out)
    assert result["policy"] == "actor" and result["episodes"] == 1 and len(result["ci95"]) == 2
    main(["rl", "plot", str(run), "--out", str(tmp_path / "c.png")])
    assert (tmp_path / "c.png").stat().st_size > 1000
    with pytest.raises(SystemExit) as exit_info:
        main(["rl", "eval", str(tmp_path / "missing")])
    assert exit_info.value.code == 2


def test_default_smoothing_window_smooths_short_curves() -> None:
    """A tenth of the curve, at least 3 points, never more than the curve."""
    from graspsrl.rl.use.plot import default_window, moving_average

    assert [default_window(n) for n in (1, 2, 11, 30, 100, 400)] == [1, 2, 3, 3, 10, 40]
    smooth = moving_average(np.array([0.0, 0.3, 0.0, 0.3]), default_window(4))
    np.testing.assert_allclose(smooth, [0.0, 0.15, 0.1, 0.2])
