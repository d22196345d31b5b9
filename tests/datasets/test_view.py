"""``graspsrl view``: panels, videos and contact sheets of one episode."""

from __future__ import annotations

import shutil

import cv2
import numpy as np
import pytest

from graspsrl.cli.main import main
from graspsrl.datasets.disentangle import level_views
from graspsrl.datasets.preprocess import PreprocessConfig, preprocess
from graspsrl.datasets.reader import open_dataset
from graspsrl.datasets.sheet import TARGET_OUTLINE, overlay_mask
from graspsrl.datasets.view import (
    CAPTION_LINES,
    GAP,
    LABEL,
    LINE,
    ViewConfig,
    episode_sheet,
    render_episode,
    render_frame,
    write_view,
)
from graspsrl.errors import ConfigError, DatasetError
from tests.datasets.synthetic import write_dataset


@pytest.fixture(scope="module")
def synthetic(tmp_path_factory) -> str:
    """5 synthetic episodes (32² frames, random masks) in 2 shards with L3."""
    path = tmp_path_factory.mktemp("syn") / "data"
    write_dataset(path, (3, 2))
    preprocess(PreprocessConfig(levels=("L3",), workers=1), path)
    return str(path)


def test_panel_layout_scene_levels_caption(synthetic):
    ds = open_dataset(synthetic)
    f = ds.frame(2)
    x3 = ds.level("L3", 2)
    panel = render_frame(f["rgb"], f["mask"], target_id=int(f["target"]), caption=["a", "b", "c"],
                         levels=[("L3", x3)])  # fmt: skip
    k = 256 // 32  # the 32² scene is upscaled ×8
    block_w = 2 * 128 + GAP
    top = max(256, 2 * 128 + GAP)  # the L3 block (two rows of tiles) is taller than the scene
    assert panel.shape == (top + GAP + CAPTION_LINES * LINE, 32 * k + GAP + block_w, 3)
    overlay = overlay_mask(f["rgb"], f["mask"], target_id=int(f["target"]))
    np.testing.assert_array_equal(panel[:256:k, :256:k], overlay)  # nearest upscale of the overlay
    x0 = 256 + GAP
    views = dict(level_views(x3, "L3"))
    for name, (r, c) in {"robot_position": (0, 0), "robot_appearance": (1, 0),
                         "world_position": (0, 1), "world_appearance": (1, 1)}.items():  # fmt: skip
        y, x = r * (128 + GAP), x0 + c * (128 + GAP)
        np.testing.assert_array_equal(panel[y + LABEL : y + 128, x : x + 128], views[name][LABEL:])
    assert (panel[top + GAP :] < 100).any()  # caption ink


def test_real_episode_outlines_the_target_and_captions_each_step(tiny_dataset):
    ds = open_dataset(tiny_dataset)
    ep = ds.episodes[0]
    panels = render_episode(ds, 0, ("L3",))
    assert len(panels) == ep.length + 1 and len({p.shape for p in panels}) == 1
    scene = panels[0][:256, :256]
    assert (scene == TARGET_OUTLINE).all(axis=-1).sum() > 20  # the yellow outline is drawn
    captions = [p[-CAPTION_LINES * LINE :] for p in panels]
    assert all(not np.array_equal(captions[t], captions[t + 1]) for t in range(ep.length))


def test_gif_has_every_frame(synthetic, tmp_path):
    from PIL import Image

    ds = open_dataset(synthetic)
    out = tmp_path / "e.gif"
    r = write_view(ViewConfig(episode=1, levels=("L3",), fps=4), synthetic, out)
    with Image.open(out) as im:
        assert im.n_frames == ds.episodes[1].length + 1 == r.panels
        assert im.size == (r.width, r.height) and im.info["duration"] == 250
        assert im.info["loop"] == 0


def test_mp4_has_every_frame(synthetic, tmp_path):
    import av

    ds = open_dataset(synthetic)
    out = tmp_path / "e.mp4"
    r = write_view(ViewConfig(episode=4), synthetic, out)
    panels = render_episode(ds, 4)
    with av.open(str(out)) as container:
        frames = [f.to_ndarray(format="rgb24") for f in container.decode(video=0)]
    assert len(frames) == ds.episodes[4].length + 1 == r.panels
    h, w = panels[0].shape[:2]
    assert frames[0].shape == (h + h % 2, w + w % 2, 3)
    psnr = [10 * np.log10(255**2 / max(np.mean((f[:h, :w].astype(float) - p) ** 2), 1e-9))
            for f, p in zip(frames, panels, strict=True)]  # fmt: skip
    assert min(psnr) > 25  # crf 18: the decoded video shows the panels


def test_png_contact_sheet_is_the_panels_in_order(synthetic, tmp_path):
    ds = open_dataset(synthetic)
    out = tmp_path / "e.png"
    r = write_view(ViewConfig(episode=0, cols=2), synthetic, out)
    panels = render_episode(ds, 0)
    sheet = cv2.imread(str(out))[..., ::-1]
    np.testing.assert_array_equal(sheet, episode_sheet(panels, 2))
    h, w = panels[0].shape[:2]
    rows = -(-len(panels) // 2)
    assert (
        sheet.shape == (rows * h + (rows + 1) * GAP, 2 * w + 3 * GAP, 3) == (r.height, r.width, 3)
    )
    np.testing.assert_array_equal(sheet[GAP : GAP + h, 2 * GAP + w : 2 * GAP + 2 * w], panels[1])


def test_rl_run_source(synthetic, tmp_path):
    run = tmp_path / "run"
    run.mkdir()
    (run / "config.json").write_text("{}")
    shutil.copytree(synthetic, run / "episodes")
    r = write_view(ViewConfig(episode=2), run, tmp_path / "v.png")
    assert r.panels == open_dataset(synthetic).episodes[2].length + 1


def test_errors(synthetic, tmp_path, capsys):
    with pytest.raises(DatasetError, match="episode 5 out of range"):
        write_view(ViewConfig(episode=5), synthetic, tmp_path / "v.gif")
    with pytest.raises(DatasetError, match="level L2 is not materialized"):
        write_view(ViewConfig(levels=("L2",)), synthetic, tmp_path / "v.gif")
    with pytest.raises(ConfigError, match="unsupported output"):
        write_view(ViewConfig(), synthetic, tmp_path / "v.avi")
    with pytest.raises(ConfigError, match="fps must be"):
        ViewConfig(fps=0)
    for argv, msg in [
        (["view", synthetic, "--episode", "9", "--out", str(tmp_path / "v.png")], "out of range"),
        (["view", synthetic, "--out", str(tmp_path / "no" / "v.png")], "directory does not exist"),
        (["view", str(tmp_path / "none"), "--out", str(tmp_path / "v.png")], "source not found"),
        (["view", synthetic, "--out", str(tmp_path / "v.png"), "--levels", "L9"], "unknown level"),
    ]:
        with pytest.raises(SystemExit) as exc:
            main(argv)
        err = capsys.readouterr().err.strip()
        assert exc.value.code == 2 and len(err.splitlines()) == 1 and msg in err, err
    assert list(tmp_path.iterdir()) == []


def test_cli_view(synthetic, tmp_path, capsys):
    out = tmp_path / "v.gif"
    main(["view", synthetic, "--episode", "3", "--out", str(out), "--levels", "L3"])
    assert out.stat().st_size > 0 and "episode 3" in capsys.readouterr().err
