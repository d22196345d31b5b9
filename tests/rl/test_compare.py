"""``graspsrl compare`` (paired comparison by bin) and ``graspsrl rl behaviour``."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from graspsrl.cli.main import main
from graspsrl.rl.use import compare as paired_compare
from graspsrl.rl.use.behaviour import behaviour


def runs(rates: list[float], bins: int, rng: np.random.Generator) -> np.ndarray:
    """(runs, bins) 0/1 successes, run r succeeding with probability rates[r] on each bin."""
    return (rng.random((len(rates), bins)) < np.asarray(rates)[:, None]).astype(float)


@pytest.fixture(scope="module")
def recordings(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    """Two scripts' recordings on the same 4 paired test bins of the tiny world (seed 7)."""
    import contextlib
    import io

    root = tmp_path_factory.mktemp("recordings")
    out = {}
    for policy in ("scripted", "scripted-clean"):
        out[policy] = root / policy
        argv = ["rollout", "--policy", policy, "--paired", "--episodes", "4", "--split", "test"]
        printed = io.StringIO()
        with contextlib.redirect_stdout(printed):
            main([*argv, "--preset", "tiny", "--seed", "7", "--record", str(out[policy]), "--json"])
        out[f"{policy}.json"] = root / f"{policy}.json"  # the evaluation's JSON, no frames
        out[f"{policy}.json"].write_text(printed.getvalue())
    return out


def test_identical_runs_add_no_spread() -> None:
    rng = np.random.default_rng(0)
    one = runs([0.3], 600, rng)
    other = runs([0.2], 600, rng)
    a, b = np.repeat(one, 3, axis=0), np.repeat(other, 3, axis=0)
    out = paired_compare.by_run(a, b, 2000, np.random.default_rng(1))
    lo, hi = out["difference_ci95_by_run"]
    diff = one.mean() - other.mean()
    assert lo < diff < hi
    # only the bins vary: about ±1.96·sd of a paired difference of two rates over 600 bins
    assert 0.05 < hi - lo < 0.12
    assert out["run_rates"]["a"] == [round(float(one.mean()), 4)] * 3
    # three equal rates per side: Welch's test has no variance to work with, and is left out
    assert "welch" not in out


def test_spread_between_runs_widens_the_interval() -> None:
    rng = np.random.default_rng(2)
    a = runs([0.15, 0.30, 0.25], 600, rng)  # training seeds far apart
    b = runs([0.20, 0.21, 0.19], 600, rng)
    by_run = paired_compare.by_run(a, b, 2000, np.random.default_rng(3))
    lo, hi = by_run["difference_ci95_by_run"]
    # the same data averaged per bin, resampled over bins only (the default interval)
    pa, pb = a.mean(0), b.mean(0)
    idx = np.random.default_rng(3).integers(0, 600, (2000, 600))
    blo, bhi = np.quantile(pa[idx].mean(1) - pb[idx].mean(1), [0.025, 0.975])
    assert hi - lo > 1.5 * (bhi - blo)
    welch = by_run["welch"]
    ra, rb = a.mean(1), b.mean(1)
    # Welch–Satterthwaite degrees of freedom, by hand
    va, vb = ra.var(ddof=1) / 3, rb.var(ddof=1) / 3
    df = (va + vb) ** 2 / (va**2 / 2 + vb**2 / 2)
    assert abs(welch["df"] - df) < 0.01
    assert abs(welch["t"] - (ra.mean() - rb.mean()) / np.sqrt(va + vb)) < 0.001
    assert welch["p"] > 0.05  # three seeds this far apart do not separate a 3-point gap


def test_compare_pairs_two_recordings_bin_by_bin(
    recordings: dict[str, Path], capsys: pytest.CaptureFixture[str]
) -> None:
    a, b = str(recordings["scripted"]), str(recordings["scripted-clean"])
    main(["compare", "--a", a, "--b", b, "--resamples", "200"])
    out = json.loads(capsys.readouterr().out)
    assert out["bins"] == 4 and out["a"] == [a] and out["b"] == [b]
    assert out["difference"] == pytest.approx(out["a_rate"] - out["b_rate"], abs=1e-4)
    lo, hi = out["difference_ci95"]
    assert lo <= out["difference"] <= hi
    assert set(out["discordant"]) == {"only_a", "only_b", "mcnemar_p"}
    # a side against itself: no difference on any resample
    same = paired_compare.compare([a], [a], resamples=200)
    assert same["difference"] == 0 and same["difference_ci95"] == [0.0, 0.0]
    # the evaluations' JSONs (per_episode outcomes, no frames) pair exactly as the recordings
    ja, jb = str(recordings["scripted.json"]), str(recordings["scripted-clean.json"])
    from_json = paired_compare.compare([ja], [jb], resamples=200)
    assert {k: v for k, v in from_json.items() if k not in ("a", "b")} == {
        k: v for k, v in paired_compare.compare([a], [b], resamples=200).items()
        if k not in ("a", "b")
    }  # fmt: skip
    mixed = paired_compare.compare([ja], [b], resamples=200)  # a JSON against a recording
    assert mixed["difference"] == from_json["difference"]


def test_compare_refuses_bad_input_in_one_line(
    recordings: dict[str, Path], tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    a = str(recordings["scripted"])
    bare = tmp_path / "old.json"  # an evaluation written before per_episode was kept
    bare.write_text(json.dumps({"policy": "actor", "success_rate": 0.5, "bin_trials": 1}))
    for argv, message in (
        (["compare", "--a", a], "both sides"),
        (["compare", "--a", a, "--b", str(tmp_path / "none")], "none"),
        (["compare", "--a", a, "--b", a, "--bogus"], "unknown option '--bogus'"),
        (["compare", a, "--b", a], "name the side first"),
        (["compare", "--a", a, "--b", str(bare)], "holds no per_episode outcomes"),
    ):
        with pytest.raises(SystemExit) as exc:
            main(argv)
        assert exc.value.code != 0
        err = capsys.readouterr().err.strip()
        assert err.startswith("error: ") and message in err and len(err.splitlines()) == 1


def test_compare_bands_the_bins_by_the_targets_distance_to_a_wall(
    recordings: dict[str, Path], tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """``--bands``: each bin falls in one band of its ``wall_cm`` (kept by the evaluation's
    JSON, a property of the bin), and each band's rates are those of its bins; a side without
    the distances takes them from ``--walls``."""
    a_json = json.loads(recordings["scripted.json"].read_text())
    b_json = json.loads(recordings["scripted-clean.json"].read_text())
    walls = a_json["per_episode"]["wall_cm"]
    assert walls == b_json["per_episode"]["wall_cm"]  # the same bins, whatever the policy
    assert len(walls) == 4 and all(-5.0 < w < 25.0 for w in walls)
    edge = float(sorted(walls)[1]) + 0.05  # two bins below, two above
    got = paired_compare.compare([str(recordings["scripted.json"])],
                                 [str(recordings["scripted-clean"])], bands=[edge])  # fmt: skip
    low, high = got["wall_bands"]
    assert low["band_cm"] == [None, edge] and high["band_cm"] == [edge, None]
    assert low["bins"] + high["bins"] == got["bins"] == 4 and low["bins"] == 2
    wins_a = np.array(a_json["per_episode"]["success"], float)
    wins_b = np.array(b_json["per_episode"]["success"], float)
    near = np.array(walls) < edge
    for row, where in ((low, near), (high, ~near)):
        assert row["a_rate"] == pytest.approx(wins_a[where].mean(), abs=1e-4)
        assert row["b_rate"] == pytest.approx(wins_b[where].mean(), abs=1e-4)
        lo, hi = row["difference_ci95"]
        assert lo <= row["difference"] <= hi
    # two recordings (no JSON on either side): the distances come from --walls
    argv = ["compare", "--a", str(recordings["scripted"]), "--b",
            str(recordings["scripted-clean"]), "--bands", f"{edge}"]  # fmt: skip
    main([*argv, "--walls", str(recordings["scripted.json"])])
    assert json.loads(capsys.readouterr().out)["wall_bands"] == got["wall_bands"]
    for extra, message in (
        ([], "have no wall_cm"),
        (["--walls", str(recordings["scripted.json"]), "--bands", "8,4"], "ascending"),
    ):
        with pytest.raises(SystemExit) as exc:
            main([*argv, *extra])
        err = capsys.readouterr().err.strip()
        assert exc.value.code != 0 and message in err and len(err.splitlines()) == 1
    with pytest.raises(SystemExit):
        main(["compare", "--a", str(recordings["scripted"]), "--b", str(recordings["scripted"]),
              "--walls", str(recordings["scripted.json"])])  # fmt: skip
    assert "add --bands" in capsys.readouterr().err


def test_behaviour_reads_a_recording(
    recordings: dict[str, Path], capsys: pytest.CaptureFixture[str]
) -> None:
    main(["rl", "behaviour", str(recordings["scripted-clean"])])
    row = json.loads(capsys.readouterr().out)
    assert row == behaviour(str(recordings["scripted-clean"]))
    assert row["episodes"] == 4 and 0 <= row["closes"] <= 1 and 0 <= row["success"] <= 1
    if row["closes"]:  # the noise-free script closes low, on the target
        assert row["close_height_cm"] < 15 and row["xy_to_target_cm"][0] < 5
