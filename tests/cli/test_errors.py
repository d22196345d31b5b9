"""The CLI as a new user meets it: usage errors exit 2 with typer's usage line, one error
line for every bad input, ``--version``, ``--set`` overrides with "did you mean", YAML
errors with their line and column, tables that stay whole when piped, one default preset."""

from __future__ import annotations

import inspect
import re
import subprocess
import sys
from pathlib import Path

import pytest

from graspsrl import __version__
from graspsrl.config import parse_sets, resolve

REPO = Path(__file__).resolve().parents[2]


def _graspsrl(*args: str) -> subprocess.CompletedProcess[str]:
    """``graspsrl ARGS`` as a user runs it (stdout and stderr piped, not a terminal)."""
    return subprocess.run(
        [sys.executable, "-m", "graspsrl", *args],
        capture_output=True, text=True, timeout=120, cwd=REPO,
    )  # fmt: skip


def test_usage_errors_exit_2_with_the_usage_line(tmp_path: Path) -> None:
    for args in (["collect"], ["collect", str(tmp_path / "ds"), "--bogus"]):
        res = _graspsrl(*args)
        lines = res.stderr.strip().splitlines()
        assert res.returncode == 2, res.stderr
        assert len(lines) == 2 and lines[0].startswith("Usage: ") and "collect" in lines[0]
        assert lines[1].startswith("error: ")
    assert "Missing argument" in _graspsrl("collect").stderr
    assert "No such option: --bogus" in _graspsrl("collect", "x", "--bogus").stderr
    assert not (tmp_path / "ds").exists()


def test_version() -> None:
    res = _graspsrl("--version")
    assert res.returncode == 0 and res.stdout.strip() == f"graspsrl {__version__}"


def test_bad_values_are_one_line_and_exit_2(tmp_path: Path, bad_input) -> None:
    out = str(tmp_path / "ds")
    err = bad_input(["collect", out, "--set", "world.gripper_forc=12"])
    assert "unknown config key 'world.gripper_forc'" in err
    assert "did you mean 'world.gripper_force'" in err
    bad = tmp_path / "bad.yaml"
    bad.write_text("episodes: 2\nworld:\n  gripper_force: [12\n  num_objects: 3\n")
    err = bad_input(["collect", out, "--config", str(bad)])
    assert re.search(r"line 4, column \d+", err) and str(bad) in err
    err = bad_input(["srl", "train", out, "--out", str(tmp_path / "r"), "--set", "stepz=3"])
    assert "did you mean 'steps'" in err
    assert "KEY=VALUE" in bad_input(["collect", out, "--set", "episodes"])
    assert "integer" in bad_input(["collect", out, "--episodes", "x"], usage=True)
    plain = tmp_path / "plain"
    plain.mkdir()
    assert "not a graspsrl dataset" in bad_input(
        ["export", "minari", str(plain), "--out", "graspsrl/x-v0"]
    )
    assert not Path(out).exists()


def test_set_overrides_dotted_keys_after_the_file_and_before_the_flags(tmp_path: Path) -> None:
    from graspsrl.collect.collector import collect_config

    assert parse_sets(["world.gripper_force=12", "episodes=4", "world.split=test"]) == {
        "world": {"gripper_force": 12, "split": "test"}, "episodes": 4,
    }  # fmt: skip
    file = tmp_path / "c.yaml"
    file.write_text("episodes: 9\nworld:\n  num_objects: 5\n")
    cfg = resolve(collect_config, "tiny", file, {"seed": 3, "episodes": None},
                  ["world.gripper_force=12", "episodes=4"])  # fmt: skip
    assert (cfg.episodes, cfg.seed, cfg.world.gripper_force) == (4, 3, 12.0)
    assert (cfg.world.num_objects, cfg.world.width) == (5, 128)  # the file, then the preset
    flags = resolve(collect_config, "tiny", None, {"episodes": 2}, ["episodes=4"])
    assert flags.episodes == 2  # flags win


def test_every_command_defaults_to_the_tiny_preset() -> None:
    from graspsrl.cli.main import build_app

    app = build_app()
    seen = []
    groups = [app, *(g.typer_instance for g in app.registered_groups)]
    for group in groups:
        for cmd in group.registered_commands:
            params = inspect.signature(cmd.callback).parameters
            if "preset" in params:
                seen.append(cmd.callback.__name__)
                assert params["preset"].default.default == "tiny", cmd.callback.__name__
    assert "rollout_cmd" in seen and len(seen) >= 5


def test_a_piped_table_keeps_its_numbers_whole(tmp_path: Path) -> None:
    res = _graspsrl("experiment", "run", "fig_a", "--scale", "paper", "--dry-run",
                    "--root", str(tmp_path))  # fmt: skip
    assert res.returncode == 0, res.stderr
    table = res.stdout + res.stderr
    assert "…" not in table
    assert re.search(r"\b\d{2,}\.\d\d\b", table)  # a cell's hours, whole (e.g. 48.87)


def test_the_readme_states_the_fps_an_export_writes() -> None:
    from graspsrl.collect.config import world_config
    from graspsrl.datasets.export_lerobot import control_fps

    text = (REPO / "README.md").read_text()
    stated = re.search(r"exports? at (\d+) fps", text)
    assert stated, "the README says at what fps a tiny dataset exports"

    class _World:  # what control_fps reads of a dataset
        config = {"world": {k: getattr(world_config("tiny"), k)
                            for k in ("move_substeps", "grip_substeps")}}  # fmt: skip

    assert int(stated.group(1)) == control_fps(_World())  # type: ignore[arg-type]


@pytest.mark.parametrize("argv", [["collect", "--help"], ["export", "minari", "--help"]])
def test_help_is_not_an_error(argv: list[str]) -> None:
    res = _graspsrl(*argv)
    assert res.returncode == 0 and "Usage:" in res.stdout


def test_whole_dataset_work_reports_progress_and_draws_only_on_a_terminal(
    tiny_dataset: str, tmp_path: Path
) -> None:
    from graspsrl.datasets.merge import merge
    from graspsrl.datasets.pack import pack, unpack
    from graspsrl.datasets.reader import open_dataset
    from graspsrl.datasets.validate import validate

    n = len(open_dataset(tiny_dataset).episodes)
    calls: dict[str, list[tuple[int, int]]] = {}

    def record(name: str):  # type: ignore[no-untyped-def]
        return lambda done, total: calls.setdefault(name, []).append((done, total))

    validate(tiny_dataset, on_episode=record("validate"))
    packed = pack(tiny_dataset, tmp_path / "p.zip", on_file=record("pack")).out
    unpack(packed, tmp_path / "u", on_file=record("unpack"))
    merge([tiny_dataset], tmp_path / "m", on_shard=record("merge"))
    assert calls["validate"][-1] == (n, n) and len(calls["validate"]) == n
    for name in ("pack", "unpack", "merge"):
        done, total = calls[name][-1]
        assert done == total >= 1 and [d for d, _ in calls[name]] == list(range(1, total + 1))
    res = _graspsrl("validate", tiny_dataset)  # piped: the result line, no bar
    assert res.returncode == 0 and res.stderr.strip().splitlines() == [
        f"ok: {n} episodes, {open_dataset(tiny_dataset).num_frames} frames"
    ]
