"""``graspsrl srl train`` / ``srl eval`` end to end on the real tiny dataset."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from graspsrl.cli.main import main


def test_cli_train_then_eval(
    tiny_dataset: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    run = tmp_path / "run"
    argv = ["srl", "train", tiny_dataset, "--model", "beta_vae", "--level", "L2", "--out", str(run)]
    main([*argv, "--preset", "tiny", "--steps", "3", "--batch-size", "4", "--seed", "1"])
    err = capsys.readouterr().err
    assert "step 3/3" in err
    meta = json.loads((run / "config.json").read_text())
    assert meta["srl"]["level"] == "L2" and meta["in_channels"] == 6 and meta["srl"]["seed"] == 1
    main(["srl", "train", tiny_dataset, "--model", "beta_vae", "--level", "L2", "--out", str(run),
          "--steps", "4", "--batch-size", "4", "--seed", "1", "--resume"])  # fmt: skip
    assert "step 4/4" in capsys.readouterr().err

    main(["srl", "eval", str(run), tiny_dataset, "--json", "--max-frames", "16"])
    metrics = json.loads(capsys.readouterr().out)
    for key in ("psnr", "mse", "probe_r2_target", "probe_r2_gripper", "knn_mse", "fm_mse"):
        assert key in metrics
    assert metrics["fm_mse"] is None and metrics["step"] == 4 and metrics["level"] == "L2"

    main(["srl", "eval", str(run), tiny_dataset, "--max-frames", "8"])
    assert "probe_r2_target" in capsys.readouterr().err

    main(["srl", "eval", str(run), tiny_dataset, "--json", "--max-frames", "16",
          "--fit-data", tiny_dataset])  # fmt: skip
    fitted = json.loads(capsys.readouterr().out)
    assert fitted["protocol"].startswith("fit: the run's training episodes")
    assert fitted["probe_r2_target"] == metrics["probe_r2_target"]
    missing = str(tmp_path / "no-such-dataset")
    with pytest.raises(SystemExit) as exc:
        main(["srl", "eval", str(run), tiny_dataset, "--fit-data", missing])
    assert exc.value.code == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("error:") and "no-such-dataset" in err and "\n" not in err


def test_cli_errors_are_one_line(
    tiny_dataset: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    with pytest.raises(SystemExit) as exc:
        main(
            [
                "srl",
                "train",
                tiny_dataset,
                "--model",
                "fmae",
                "--level",
                "L3",
                "--out",
                str(tmp_path / "r"),
            ]
        )
    assert exc.value.code == 2
    err = capsys.readouterr().err.strip()
    assert (
        err == "error: unknown model 'fmae'; known: ae, vae, beta_vae, sae, fm, fm_ae, fm_beta_vae"
    )
    with pytest.raises(SystemExit) as exc:
        main(["srl", "eval", str(tmp_path / "nothing"), tiny_dataset])
    assert exc.value.code == 2
    assert capsys.readouterr().err.strip().startswith("error: not an SRL run")
