"""The dataset card: written at collect, refreshed by preprocess and `graspsrl card`,
checked by validate."""

from __future__ import annotations

import shutil

import cv2
import pytest
import yaml

from graspsrl.cli.main import main
from graspsrl.datasets import open_dataset
from graspsrl.datasets.card import content_digest, render_card
from graspsrl.datasets.validate import validate


def test_the_collected_card_describes_the_store(tiny_dataset) -> None:
    from pathlib import Path

    root = Path(tiny_dataset)
    text = (root / "README.md").read_text()
    ds = open_dataset(tiny_dataset)
    assert text == render_card(ds)  # refreshed by preprocess: levels listed
    front = yaml.safe_load(text.split("---")[1])
    assert front["license"] and front["task_categories"] == ["robotics"]
    assert front["size_categories"] == ["n<1K"] and "graspsrl" in front["tags"]
    assert "pretty_name" in front
    for name in ds.frame_arrays:
        assert f"| `{name}` |" in text
    assert "| `levels/L3` | uint8 |" in text and "levels present: L0, L1, L2, L3" in text
    n, ok = len(ds.episodes), sum(e.success for e in ds.episodes)
    assert f"**{ok}/{n} = " in text and "95% Wilson interval" in text
    world = ds.meta["config"]["world"]
    assert content_digest(ds) in text and f'"num_objects": {world["num_objects"]}' in text
    assert world["world_version"] == "v4" and world["num_objects"] == 55
    assert "random_urdfs" in text and ds.meta["versions"]["zarr"] in text
    snippet = text.split("```python")[1].split("```")[0].strip().splitlines()
    assert len(snippet) == 5 and "open_dataset" in snippet[1]
    sheet = cv2.imread(str(root / "sheet.png"))
    assert sheet is not None and sheet.shape[0] <= 512 and sheet.shape[1] <= 512


def test_validate_catches_an_edited_card_and_card_restores_it(tiny_dataset, tmp_path, capsys):
    path = tmp_path / "copy"
    shutil.copytree(tiny_dataset, path)
    (path / "README.md").write_text((path / "README.md").read_text() + "\nhand edit\n")
    report = validate(str(path))
    assert not report["ok"] and len(report["problems"]) == 1
    assert "dataset card disagrees" in report["problems"][0]
    main(["card", str(path), "--license", "mit"])
    assert validate(str(path))["ok"]
    assert "license: mit" in (path / "README.md").read_text()
    (path / "README.md").write_text("hand written\n")
    with pytest.raises(SystemExit):
        main(["validate", str(path)])
    (path / "README.md").unlink()  # e.g. a killed collect: the data is fine, the card absent
    report = validate(str(path))
    assert report["ok"] and "no dataset card" in report["warnings"][0]
