#!/usr/bin/env bash
# Trains the shipped CPU cloth GNN, assets/cloth/gnn-cpu.bpk, and evaluates it against the
# implicit solver (the evaluation table in assets/cloth/README.md).
#
#   scripts/train_shipped_gnn.sh [RUN_DIR] [MINUTES]
#
# The shipped model is the checkpoint chosen by one-step quality on a validation walk (see
# assets/cloth/README.md: it-0002500 of a 58-minute budget); this script copies the final
# model.bpk, so compare checkpoints with scripts/eval_gnn.sh before replacing the shipped one.
# Pinned: configs/gnn-train.toml as written (seed 0, width 32, a 5-block
# coarse/fine schedule), the CC0 demo body, procedural skirts and tops, motions walk/arms/twist/turn.
# Resumable: rerun the same command and it continues the newest checkpoint in RUN_DIR
# (train.max_minutes is the budget of one invocation). A user with a GPU runs the same config
# longer or wider: --set runtime.backend=wgpu --set model.latent_size=128 (build with
# --features wgpu).
set -euo pipefail
cd "$(dirname "$0")/.."
RUN=${1:-runs/gnn-cpu}
MINUTES=${2:-60}
PICA=${PICA:-target/release/pica}
[ -x "$PICA" ] || { echo "build first: cargo build --release (or set PICA=path/to/pica)"; exit 1; }

resume=()
[ -f "$RUN/checkpoints/latest" ] && resume=(--resume)
"$PICA" cloth gnn train --config configs/gnn-train.toml --out "$RUN" "${resume[@]}" \
  --set train.max_minutes="$MINUTES"
cp "$RUN/model.bpk" assets/cloth/gnn-cpu.bpk

# The evaluation table of assets/cloth/README.md: held-out cases against the implicit solver.
scripts/eval_gnn.sh assets/cloth/gnn-cpu.bpk "$RUN/eval" "${FRAMES:-300}"
