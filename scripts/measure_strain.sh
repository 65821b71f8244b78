#!/usr/bin/env bash
# The edge-strain table of README.md (issue "Fitting the garment's material", session 20): the
# demo capture trained 600 iterations with configs/demo.toml (as scripts/measure_tryon.sh trains
# its runs: one thread, loss.normal = 0.01) at several `loss.strain` weights and rest shapes,
# each scored by `pica eval --no-lpips` and, for the runs named in FITS, fitted by
# `pica cloth fit --run` (top-loop pins, first-frame rest, 8 steps, density given) with the
# reconstruction's strain and motion against the ground truth's in the fit's summary.
#
#   scripts/measure_strain.sh [OUT]        (default runs/strain; from the repository root)
#
# Runs two trainings at a time (one thread each). About 25 minutes on 2 cores; reruns skip
# finished runs. Environment: PICA (the binary, default target/release/pica).
set -euo pipefail
P=${PICA:-target/release/pica}
R=${1:-runs/strain}
mkdir -p "$R"
[ -d "$R/capture" ] || $P synth --out "$R/capture"
train() { # name weight rest
  [ -e "$R/$1/checkpoints/latest" ] && return
  $P train --config configs/demo.toml --capture "$R/capture" --out "$R/$1" \
    --set train.iterations=600 --set runtime.threads=1 --set train.max_minutes=0 \
    --set train.eval_every=0 --set loss.normal=0.01 --set "loss.strain=$2" \
    --set "avatar.strain_rest=\"$3\"" > "$R/$1.log" 2>&1
  $P eval "$R/$1" --no-lpips > "$R/$1.eval.log" 2>&1
}
fit() { # name out [--set …]
  local n=$1 out=$2
  shift 2
  [ -e "$R/$out/fit.json" ] && return
  $P cloth fit --run "$R/$n" --out "$R/$out" --density 0.20022 \
    --set start.lame_mu=50000 --set start.bending=1e-4 --set fit.max_frames=8 \
    --set fit.landscape_size=0 --set 'fit.pin_rule="top-loop"' --set 'fit.rest="first-frame"' \
    --set runtime.threads=1 "$@" > "$R/$out.log" 2>&1
}
# w = 1e-9 logs the term without moving anything: the run without the strain term.
train none 1e-9 first-frame & train c01 0.1 canonical & wait
train f01 0.1 first-frame & train c1 1.0 canonical & wait
train f1 1.0 first-frame
fit none none-fit & fit f1 f1-fit & wait
fit none none-fit-s1 --set fit.smooth=1.0 & fit none none-fit-s2 --set fit.smooth=2.0 & wait
for n in none c01 f01 c1 f1; do
  printf '%s: ' "$n"
  grep -E '^\| novel (view|pose)' "$R/$n.eval.log" | awk -F'|' '{printf "%s %s / %s  ", $2, $5, $8}'
  echo
done
for f in none-fit f1-fit none-fit-s1 none-fit-s2; do
  echo "$f:"
  grep -E 'fitted|did not converge|edge strain|motion per frame|RMS there' "$R/$f.log" | sed 's/^/  /'
done
