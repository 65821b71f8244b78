#!/usr/bin/env bash
# The virtual try-on figures of README.md (issue #16): two synthetic captures with different body
# shapes and garments (the demo skirt at β = 0; the top on a heavier body, weight +2), each trained
# 600 iterations with configs/demo.toml on its clothed template (one thread each, side by side;
# with the normal-consistency weight those figures were measured at, loss.normal = 0.01),
# then each wears the other's garment through its own held-out motion, by the solver and by LBS
# (and the top-wearer in the skirt by the shipped GNN), plus a turntable.
# Usage: scripts/measure_tryon.sh [OUT] (default runs/tryon), from the repository root, after
# `cargo build --release`. About 20 minutes on 2 cores; reruns skip finished captures and runs.
set -euo pipefail
P=${PICA:-target/release/pica}
R=${1:-runs/tryon}
mkdir -p "$R"
[ -d "$R/capB" ] || $P synth --out "$R/capB"
[ -d "$R/capA" ] || $P synth --set 'garment.kind="top"' --set 'subject.betas=[0.0,2.0,0.0,0.0]' --out "$R/capA"
train() {
  [ -e "$R/run$1/checkpoints/latest" ] && return
  $P train --config configs/demo.toml --capture "$R/cap$1" --out "$R/run$1" \
    --set train.iterations=600 --set runtime.threads=1 --set train.max_minutes=0 \
    --set train.eval_every=0 --set loss.normal=0.01 > "$R/train$1.log" 2>&1
}
train A & train B & wait
tryon() { # wearer garment motion-capture driver out
  $P tryon --avatar "$R/$1" --garment "$R/$2" --motion "$R/$3/ground_truth/heldout/smpl_params.npz" \
    --cloth "$4" --out "$R/$5" > "$R/$5.log" 2>&1
}
tryon runA runB capA solver AB-solver
tryon runA runB capA lbs AB-lbs
tryon runA runB capA gnn AB-gnn
tryon runB runA capB solver BA-solver
tryon runB runA capB lbs BA-lbs
$P tryon --avatar "$R/runA" --garment "$R/runB" --out "$R/AB-turn" > "$R/AB-turn.log" 2>&1
for d in AB-solver AB-lbs AB-gnn BA-solver BA-lbs AB-turn; do
  python3 - "$R/$d/tryon.json" <<'PY'
import json, sys
r = json.load(open(sys.argv[1])); a = r["animation"]; c = r["colours"]; f = r["fit"]
print(f"{sys.argv[1]}: inside worst {100*a['inside_max']:.2f}% mean {100*a['inside_mean']:.2f}%, "
      f"garment colour {c['garment_difference']:.4f}, body colour {c['body_difference']:.4f}, "
      f"transfer {1e3*f['transfer_mean']:.1f}/{1e3*f['transfer_max']:.1f} mm, "
      f"inside after transfer {100*f['inside_after_transfer']:.2f}%, inpainted {f['inpainted_body_faces']}")
PY
done
