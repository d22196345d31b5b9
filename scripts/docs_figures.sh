#!/usr/bin/env bash
# The README's world figures, from the default (v4) world: one cpu-preset test episode, seed 0.
#   docs/camera.png  the first frame, each body's mask tinted, the target outlined
#   docs/levels.png  L0-L3 of that frame
set -euo pipefail
tmp="$(mktemp -d)"; trap 'rm -rf "$tmp"' EXIT
graspsrl collect "$tmp/fig" --preset cpu --episodes 1 --workers 1 --split test --seed 0 >/dev/null
graspsrl preprocess "$tmp/fig" --levels L0,L1,L2,L3 --workers 1 >/dev/null
graspsrl inspect "$tmp/fig" --level L3 --sheet docs/levels.png >/dev/null
python - "$tmp/fig" <<'PY'
import sys, cv2
from graspsrl.datasets import open_dataset
from graspsrl.datasets.sheet import overlay_mask
ds = open_dataset(sys.argv[1]); ep = ds.episodes[0]; f = ds.frame(ep.start)
img = overlay_mask(f["rgb"], f["mask"], robot_ids=tuple(ds.meta["robot_ids"]), target_id=ep.target)
cv2.imwrite("docs/camera.png", cv2.cvtColor(img, cv2.COLOR_RGB2BGR))
PY
