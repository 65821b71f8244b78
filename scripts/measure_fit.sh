#!/usr/bin/env bash
# Measures `pica cloth fit` (issue #14) on synthetic captures made with three materials inside
# HOOD's ranges (stiff-and-heavy, middle, soft-and-light), from their ground_truth/cloth.npz:
# with the density given (μ, λ, k fitted) and without (all four; the ratios are what is
# determined). The captures are the demo's (body, skirt, 60 + 30 frames, the solver at two
# substeps) with 4 cameras at 64x64, since only the cloth is used here.
# Usage: scripts/measure_fit.sh [OUT_DIR] [extra `pica cloth fit` args, e.g. --set fit.max_frames=24]
# Leaves OUT_DIR/<material>/{capture,fit-density,fit-all}/ and prints one line per fit.
set -euo pipefail
out=${1:-target/measure-fit}
shift || true
pica=${PICA:-target/release/pica}
small=(--set cameras.count=4 --set cameras.width=64 --set cameras.height=64 --set heldout.cameras=1)
declare -A materials=(
  [heavy]="0.5 60000 80000 8e-4"
  [middle]="0.25 35000 30000 1e-4"
  [light]="0.08 18000 8000 5e-6"
)
mkdir -p "$out"
for name in heavy middle light; do
  read -r density mu lambda bending <<<"${materials[$name]}"
  cap="$out/$name/capture"
  if [ ! -f "$cap/ground_truth/cloth.npz" ]; then
    rm -rf "$cap"
    "$pica" synth --config configs/synth-demo.toml --out "$cap" "${small[@]}" \
      --set cloth.material.density="$density" --set cloth.material.lame_mu="$mu" \
      --set cloth.material.lame_lambda="$lambda" --set cloth.material.bending="$bending"
  fi
  for mode in density all; do
    extra=()
    if [ "$mode" = density ]; then extra=(--density "$density"); fi
    rm -rf "$out/$name/fit-$mode"
    echo "== $name ($density, $mu, $lambda, $bending), fit with $mode"
    "$pica" cloth fit --sequence "$cap/ground_truth/cloth.npz" --out "$out/$name/fit-$mode" \
      "${extra[@]}" "$@"
  done
done
