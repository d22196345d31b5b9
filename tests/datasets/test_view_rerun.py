"""``graspsrl view --rerun``: one episode as a rerun recording, read back with rerun's API."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from graspsrl.cli.main import main
from graspsrl.datasets.reader import open_dataset

rr = pytest.importorskip("rerun")


def _table(path: Path):
    rec = rr.dataframe.load_recording(str(path))
    return rec.view(index="step", contents="/**").select().read_all()


def _image(table, entity: str, row: int, dtype=np.uint8) -> np.ndarray:
    buf = np.asarray(table.column(f"{entity}:buffer")[row].as_py()[0], np.uint8)
    fmt = table.column(f"{entity}:format")[row].as_py()[0]
    return np.frombuffer(buf.tobytes(), dtype).reshape(fmt["height"], fmt["width"], -1)


def test_an_episode_is_saved_as_rrd_and_read_back_equal(
    tiny_dataset: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    ds = open_dataset(tiny_dataset)
    k = 1
    ep = ds.episodes[k]
    out = tmp_path / "ep.rrd"
    main(["view", tiny_dataset, "--episode", str(k), "--rerun", "--save", str(out)])
    assert out.is_file() and f"→ {out}" in capsys.readouterr().err
    t = _table(out)
    assert t.column("step").to_pylist() == list(range(ep.length + 1))
    a = ds.episode_arrays(k)
    terminated, _ = ds.terminated(k)
    for step in range(ep.length + 1):
        assert np.array_equal(_image(t, "/scene/rgb:Image", step), a["rgb"][step])
        classes = _image(t, "/scene/mask:SegmentationImage", step, np.uint16)[..., 0]
        assert np.array_equal(classes.astype(np.int32) - 1, a["mask"][step])
        for i, name in enumerate(("x", "y", "z", "yaw", "gripper", "terminate")):
            got = t.column(f"/action/{name}:Scalars:scalars")[step].as_py()[0]
            assert got == pytest.approx(float(a["action"][step, i]))
        reward = t.column("/reward:Scalars:scalars")[step].as_py()[0]
        assert reward == pytest.approx(float(a["reward"][step]))
        height = t.column("/state/gripper_height:Scalars:scalars")[step].as_py()[0]
        assert height == pytest.approx(float(a["state"][step, 1]))
        tx = t.column("/truth/target_pose/x:Scalars:scalars")[step].as_py()[0]
        assert tx == pytest.approx(float(a["truth/target_pose"][step, 0]))
    assert t.column("/terminated:Scalars:scalars")[ep.length - 1].as_py()[0] == float(
        terminated[-1]
    )
    for lv in ds.levels:  # every materialized level's views
        assert any(c.startswith(f"/levels/{lv}/") for c in t.column_names)
    l3 = ds.episode_arrays(k, ["levels/L3"])["levels/L3"][0]
    assert np.array_equal(
        _image(t, "/levels/L3/robot_position:Image", 0), l3[0:3].transpose(1, 2, 0)
    )
    context = str(t.column("/scene/mask:AnnotationContext:context")[0].as_py())
    for label in ("'robot'", "'target'", "'background'", "'object "):
        assert label in context


def test_without_display_or_save_it_writes_episode_k_and_says_how_to_open_it(
    tiny_dataset: str,
    tmp_path: Path,
    monkeypatch: pytest.MonkeyPatch,
    capsys: pytest.CaptureFixture[str],
) -> None:
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    monkeypatch.chdir(tmp_path)
    main(["view", tiny_dataset, "--episode", "0", "--rerun", "--levels", "L3"])
    assert (tmp_path / "episode_0.rrd").is_file()
    assert "open: rerun episode_0.rrd" in capsys.readouterr().err
    cols = _table(tmp_path / "episode_0.rrd").column_names
    assert any(c.startswith("/levels/L3/") for c in cols)
    assert not any(c.startswith("/levels/L2/") for c in cols)


def test_bad_inputs_are_one_line_and_exit_2(tiny_dataset: str, tmp_path: Path, bad_input) -> None:
    cases = [
        ["view", tiny_dataset, "--episode", "99", "--rerun", "--save", str(tmp_path / "a.rrd")],
        ["view", tiny_dataset, "--rerun", "--save", str(tmp_path / "a.mp4")],
        ["view", tiny_dataset, "--save", str(tmp_path / "a.rrd")],
        ["view", tiny_dataset],
    ]
    for args in cases:
        bad_input(args)
    assert not (tmp_path / "a.rrd").exists()
