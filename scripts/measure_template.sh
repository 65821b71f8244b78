#!/usr/bin/env bash
# Measures `pica avatar template` against the ground truth of synthetic captures (issue #18):
# the demo skirt and the A-line skirt (garment.flare=0.18, garment.hem=1.1), each at the demo's
# cameras (24 views, 256x256) but with short motions (only frame 0 is reconstructed).
# Usage: scripts/measure_template.sh [OUT_DIR] [extra `pica avatar template` args, e.g. --set ...]
# Prints one ground-truth line per capture and leaves OUT_DIR/{demo,aline}/template/report.json.
set -euo pipefail
out=${1:-target/measure-template}
shift || true
pica=${PICA:-target/release/pica}
short=(--set motion.train_frames=3 --set motion.heldout_frames=3)
mkdir -p "$out"
for name in demo aline; do
  garment=()
  if [ "$name" = aline ]; then garment=(--set garment.flare=0.18 --set garment.hem=1.1); fi
  if [ ! -f "$out/$name/capture/calibration.csv" ]; then
    rm -rf "$out/$name/capture"
    "$pica" synth --config configs/synth-demo.toml --out "$out/$name/capture" "${short[@]}" "${garment[@]}"
  fi
  rm -rf "$out/$name/template"
  echo "== $name"
  "$pica" avatar template --capture "$out/$name/capture" --out "$out/$name/template" \
    --compare-ground-truth "$@"
done
