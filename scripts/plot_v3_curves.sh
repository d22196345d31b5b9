#!/bin/bash
# the v3 learning curves (issue 31 must-show 5): every v3 arm's seed-0 run, plus L1/L2
cd "$(dirname "$0")/.."
R=runs/experiments/rl
for X in steps time; do
graspsrl rl plot $R/truth-scene-L3-d4pg-frozen-s0-e0061a3acbb8 runs/r18/rl/truth-plan-L3-d4pg-frozen-s0-1f98c2d7dd34 \
  runs/r20a/rl/wide-L3-d4pg-frozen-s0-1963b4a5f311 runs/r20b/rl/wide-nobc-L3-d4pg-frozen-s0-c79dab3078f3 \
  $R/fm_ae-L3-d4pg-frozen-s0-35bcf122e472 $R/fm_ae-L2-d4pg-frozen-s0-0c359e00e014 $R/fm_ae-L1-d4pg-frozen-s0-06936d588e29 \
  $R/fm_ae-L0-d4pg-frozen-s0-71781a13d5a8 $R/random-L3-d4pg-frozen-s0-ebb08e530433 \
  --x $X --window 3 --label "truth-scene (r17)" --label "truth-plan (r18)" --label "truth-scene wide (r20)" \
  --label "truth-scene wide, no BC (r20b)" --label "FM+AE L3" --label "FM+AE L2" --label "FM+AE L1" \
  --label "FM+AE L0 (any object)" --label "random encoder L3" \
  --line expert=0.837 --line "scripted σ0.05=0.337" --line scripted-clean=0.40 \
  --title "v3 world, D4PG, seed 0 ($X)" --out docs/learning_curves_v3_$X.png
done
