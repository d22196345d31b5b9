"""The on-disk truth: Zarr schema, crash-safe writer, reader, L0–L3, preprocessing, export."""

from graspsrl.datasets.disentangle import LEVEL_CHANNELS, LEVELS, disentangle
from graspsrl.datasets.reader import EpisodeRecord, GraspDataset, Transition, open_dataset

__all__ = [
    "LEVELS",
    "LEVEL_CHANNELS",
    "EpisodeRecord",
    "GraspDataset",
    "Transition",
    "disentangle",
    "open_dataset",
]
