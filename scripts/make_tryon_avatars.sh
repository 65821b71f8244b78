#!/usr/bin/env bash
# The shipped portable avatars of the try-on panels (issue #16), each a top-wearer whose garment
# the demo's skirt-wearer puts on:
#   assets/avatars/top.avatar.npz       the demo body (CC0 MakeHuman, assets/body/makehuman-demo.npz)
#                                       at shape weight +2, wearing the procedural top; configs/demo.toml (at
#                                       loss.normal = 0.01, the weight it was made with),
#                                       600 iterations, one thread (as scripts/measure_tryon.sh's runA)
#   assets/avatars/top-tiny.avatar.npz  the tiny test body (makehuman-test.npz) of configs/synth-tiny.toml,
#                                       wearing the top; configs/test.toml, 60 iterations (`pica demo --quick`)
# Usage: scripts/make_tryon_avatars.sh [WORK] (default runs/avatars), from the repository root,
# after `cargo build --release`. About 10 minutes on one core; reruns skip finished captures and runs.
set -euo pipefail
P=${PICA:-target/release/pica}
W=${1:-runs/avatars}
mkdir -p "$W" assets/avatars
[ -d "$W/cap-top" ] || $P synth --set 'garment.kind="top"' --set 'subject.betas=[0.0,2.0,0.0,0.0]' --out "$W/cap-top"
[ -e "$W/run-top/checkpoints/latest" ] || $P train --config configs/demo.toml --capture "$W/cap-top" \
  --out "$W/run-top" --set train.iterations=600 --set runtime.threads=1 --set train.max_minutes=0 \
  --set train.eval_every=0 --set loss.normal=0.01 > "$W/train-top.log" 2>&1
[ -d "$W/cap-top-tiny" ] || $P synth --config configs/synth-tiny.toml --set 'garment.kind="top"' --out "$W/cap-top-tiny"
[ -e "$W/run-top-tiny/checkpoints/latest" ] || $P train --config configs/test.toml --capture "$W/cap-top-tiny" \
  --out "$W/run-top-tiny" --set train.iterations=60 --set runtime.threads=1 --set train.eval_every=0 \
  --set train.snapshot_every=0 > "$W/train-top-tiny.log" 2>&1
$P avatar export --run "$W/run-top" --out assets/avatars/top.avatar.npz
$P avatar export --run "$W/run-top-tiny" --out assets/avatars/top-tiny.avatar.npz
