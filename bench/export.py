"""Export throughput: LeRobot (images / video, with and without L3) and HDF5, as JSON.

    python bench/export.py                         # collects a tiny dataset (8 episodes)
    python bench/export.py --preset cpu -n 4       # the paper's 360² scene, 4 episodes
    python bench/export.py --data DATA             # an existing dataset with L3
    python bench/export.py --preset cpu -n 4 --frame-png docs/export_frame.png

Each row: frames written (LeRobot: steps; HDF5: samples), seconds of the export call (the
lerobot import excluded: it is paid once), frames/s, bytes on disk, and for videos the
scene PSNR against the source. ``--frame-png`` also draws one frame as LeRobot returns it
from the lossless ``images+L3`` export (the scene and the four L3 images, labelled by key).
"""

from __future__ import annotations

import argparse
import json
import os
import tempfile
import time
import warnings
from pathlib import Path

import numpy as np


def _du(path: Path) -> int:
    if path.is_file():
        return path.stat().st_size
    return sum(p.stat().st_size for p in path.rglob("*") if p.is_file())


def _scene_psnr(out: Path, repo_id: str, data: str) -> float:
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    from graspsrl.datasets.reader import open_dataset

    ds = open_dataset(data)
    lr = LeRobotDataset(repo_id, root=out, video_backend="pyav")
    se, i = [], 0
    for ep in ds.episodes:
        rgb = ds.episode_arrays(ep.index, ("rgb",))["rgb"]
        for t in range(ep.length):
            x = (lr[i]["observation.images.scene"].permute(1, 2, 0).numpy() * 255).round()
            se.append(np.mean((x - rgb[t].astype(np.float64)) ** 2))
            i += 1
    return float(10 * np.log10(255.0**2 / np.mean(se)))


def _frame_png(out: Path, repo_id: str, index: int, path: Path) -> None:
    """Frame ``index`` of a reloaded LeRobot export: scene + L3 images, labelled, as PNG."""
    import cv2
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    lr = LeRobotDataset(repo_id, root=out, video_backend="pyav")
    item = lr[index]
    pad, label = 8, 18
    tiles = [
        (key, (item[key].permute(1, 2, 0).numpy() * 255).round().astype(np.uint8))
        for key in lr.meta.camera_keys
    ]
    (scene_key, scene), views = tiles[0], tiles[1:]
    s = views[0][1].shape[0]
    height = max(scene.shape[0], 2 * (s + label) + pad) + label + 2 * pad
    width = scene.shape[1] + 2 * s + 4 * pad
    sheet = np.full((height, width, 3), 240, np.uint8)

    def put(image: np.ndarray, key: str, y: int, x: int) -> None:
        sheet[y + label : y + label + image.shape[0], x : x + image.shape[1]] = image
        text = key.removeprefix("observation.images.")
        cv2.putText(sheet, text, (x, y + label - 5), cv2.FONT_HERSHEY_SIMPLEX, 0.38, (20, 20, 20))

    put(scene, scene_key, pad, pad)
    for j, (key, image) in enumerate(views):  # robot column, world column (L3 channel order)
        col, row = divmod(j, 2)
        put(image, key, pad + row * (s + label + pad), scene.shape[1] + 2 * pad + col * (s + pad))
    caption = (
        f"episode {int(item['episode_index'])}  frame {int(item['frame_index'])}  "
        f"action ({', '.join(f'{v:+.2f}' for v in item['action'].tolist())})  "
        f"next.reward {float(item['next.reward']):+.2f}"
    )
    cv2.putText(sheet, caption, (pad, height - pad), cv2.FONT_HERSHEY_SIMPLEX, 0.38, (20, 20, 20))
    cv2.imwrite(str(path), sheet[..., ::-1])


def _collect(preset: str, episodes: int, path: Path) -> str:
    import dataclasses

    from graspsrl.collect.collector import collect, collect_config
    from graspsrl.datasets.preprocess import PreprocessConfig, preprocess

    cfg = dataclasses.replace(collect_config(preset), episodes=episodes, workers=1)
    collect(cfg, path)
    preprocess(PreprocessConfig(levels=("L3",), workers=1), path)
    return str(path)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--data", default=None)
    parser.add_argument("--preset", default="tiny")
    parser.add_argument("-n", "--episodes", type=int, default=8)
    parser.add_argument("--frame-png", type=Path, default=None)
    args = parser.parse_args()
    os.environ.setdefault("HF_HUB_OFFLINE", "1")
    warnings.filterwarnings("ignore", message="The video decoding and encoding capabilities")

    from graspsrl.datasets.export_hdf5 import HDF5ExportConfig, export_hdf5
    from graspsrl.datasets.export_lerobot import LeRobotExportConfig, export_lerobot
    from graspsrl.datasets.reader import open_dataset

    with tempfile.TemporaryDirectory() as tmp:
        work = Path(tmp)
        data = args.data or _collect(args.preset, args.episodes, work / "data")
        ds = open_dataset(data)
        h, w = ds.frame(0)["rgb"].shape[:2]
        t0 = time.perf_counter()
        import lerobot.datasets.lerobot_dataset  # noqa: F401 - pay the import before timing

        rows: list[dict] = [{"lerobot_import_s": round(time.perf_counter() - t0, 2)}]
        runs = [
            ("images", LeRobotExportConfig()),
            ("images+L3", LeRobotExportConfig(levels=("L3",))),
            ("video(libsvtav1)", LeRobotExportConfig(video=True)),
            ("video(libsvtav1)+L3", LeRobotExportConfig(video=True, levels=("L3",))),
            ("video(h264)", LeRobotExportConfig(video=True, vcodec="h264")),
        ]
        for k, (name, cfg) in enumerate(runs):
            r = export_lerobot(cfg, data, work / f"lr{k}")
            row = {
                "export": f"lerobot {name}",
                "frames": r.frames,
                "seconds": round(r.seconds, 2),
                "frames_per_s": round(r.frames / r.seconds, 1),
                "bytes": _du(r.out),
            }
            if cfg.video:
                row["scene_psnr_db"] = round(_scene_psnr(r.out, r.repo_id, data), 2)
            elif cfg.levels and args.frame_png is not None:
                ep = ds.episodes[0]
                _frame_png(r.out, r.repo_id, ep.length // 2, args.frame_png)
            rows.append(row)
        for comp in ("gzip", "lzf"):
            hr = export_hdf5(HDF5ExportConfig(compression=comp), data, work / f"d_{comp}.hdf5")
            rows.append(
                {
                    "export": f"hdf5 {comp} ({', '.join(hr.keys)})",
                    "frames": hr.samples,
                    "seconds": round(hr.seconds, 2),
                    "frames_per_s": round(hr.samples / hr.seconds, 1),
                    "bytes": hr.bytes,
                }
            )
        info = {"data": data, "episodes": len(ds.episodes), "image": [h, w], "levels": ds.levels}
        print(json.dumps({"dataset": info, "results": rows}, indent=1))


if __name__ == "__main__":
    main()
