#!/usr/bin/env bash
# Evaluates a cloth GNN against the implicit solver on held-out cases (issue "Training the cloth
# GNN": one-step gap ratio, free rollouts scored by HOOD's protocol, distance between the two
# rollouts, speed), and writes OUT/summary.md.
#
#   scripts/eval_gnn.sh MODEL.bpk OUT [FRAMES]
#   CASES="skirt-heldout" scripts/eval_gnn.sh ...   # a subset of the cases
#
# Cases (sequences by the implicit solver with one step per frame, via `pica synth` with a
# token camera rig): the demo skirt on the demo body in the synthetic capture's held-out motion
# (squat + twist + turn) and in a squat (both motions no training sample uses), and the CC0
# helper skirt (a garment family left out of training) in the held-out motion.
# Re-running into the same OUT keeps its captures and solver rollouts (they do not depend on
# the model), so comparing checkpoints costs only the GNN's part.
set -euo pipefail
cd "$(dirname "$0")/.."
MODEL=$1
OUT=$2
FRAMES=${3:-300}
PICA=${PICA:-target/release/pica}
mkdir -p "$OUT"
CHEAP=(--set motion.train_frames=16 --set "motion.heldout_frames=$FRAMES" --set cameras.count=4
  --set cameras.width=32 --set cameras.height=32 --set heldout.cameras=1
  --set render.supersample=1 --set cloth.solver.substeps=1)
declare -A EXTRA=(
  [skirt-heldout]=""
  [skirt-squat]="--set motion.heldout=squat"
  [cc0skirt-heldout]="--set garment.kind=obj"
)
CASES=${CASES:-skirt-heldout skirt-squat cc0skirt-heldout}
for case in $CASES; do
  cap="$OUT/$case/capture"
  mkdir -p "$OUT/$case"
  if [ ! -f "$cap/ground_truth/heldout/ground_truth/cloth.npz" ]; then
    # shellcheck disable=SC2086
    "$PICA" synth --out "$cap" "${CHEAP[@]}" ${EXTRA[$case]} > "$OUT/$case/synth.log"
  fi
  seq="$cap/ground_truth/heldout/ground_truth/cloth.npz"
  garment="$cap/ground_truth/garment_rest.obj"
  "$PICA" cloth gnn eval --gnn "$MODEL" --sequence "$seq" --json "$OUT/$case/one_step.json"
  for driver in solver gnn; do
    gnn=()
    [ "$driver" = gnn ] && gnn=(--gnn "$MODEL")
    # The solver's rollout does not depend on the model: kept when OUT already holds it.
    [ "$driver" = solver ] && [ -f "$OUT/$case/solver/sequence.npz" ] && continue
    "$PICA" cloth simulate --driver "$driver" "${gnn[@]}" --garment "$garment" \
      --body-motion "$seq" --pin-top 0.01 --frames "$((FRAMES - 1))" --out "$OUT/$case/$driver" \
      > "$OUT/$case/$driver.log"
  done
  "$PICA" cloth eval "$OUT/$case/solver/sequence.npz" --json "$OUT/$case/solver.eval.json" > /dev/null
  "$PICA" cloth eval "$OUT/$case/gnn/sequence.npz" --reference "$OUT/$case/solver/sequence.npz" \
    --json "$OUT/$case/gnn.eval.json" > /dev/null
done
python3 - "$OUT" $CASES <<'PY'
import json, sys, os
out = sys.argv[1]
rows = []
for case in sys.argv[2:]:
    d = os.path.join(out, case)
    one = json.load(open(os.path.join(d, "one_step.json")))
    ev = {k: json.load(open(os.path.join(d, f"{k}.eval.json"))) for k in ["solver", "gnn"]}
    rep = {k: json.load(open(os.path.join(d, k, "report.json"))) for k in ["solver", "gnn"]}
    def ms(r):
        fr = r["frames"]
        return 1e3 * sum(f.get("seconds", 0.0) for f in fr) / max(len(fr), 1)
    g, s = ev["gnn"]["mean"], ev["solver"]["mean"]
    ref = ev["gnn"]["reference"]
    rows.append(f"| {case} | {one['gap_ratio_mean']:.3f} | {one['gap_ratio_p95']:.3f} | {1e3*one['distance_mean']:.2f} "
                f"| {s['total']:.4g} / {g['total']:.4g} | {s['grad_norm']:.3g} / {g['grad_norm']:.3g} "
                f"| {100*s['penetration_fraction']:.2f}% / {100*g['penetration_fraction']:.2f}% "
                f"| {1e3*ref['mean']:.1f} / {1e3*ref['p95']:.1f} | {100*s['max_edge_strain']:.1f}% / {100*g['max_edge_strain']:.1f}% "
                f"| {ms(rep['solver']):.0f} / {ms(rep['gnn']):.0f} |")
head = ("| case | one-step gap ratio, mean | p95 | one-step distance to solver (mm) | rollout total E, solver / GNN (J) "
        "| grad norm, solver / GNN | penetration, solver / GNN | GNN−solver distance, mean / p95 (mm) | max edge strain, solver / GNN | ms per frame, solver / GNN |\n"
        "|---|---|---|---|---|---|---|---|---|---|")
text = head + "\n" + "\n".join(rows) + "\n"
open(os.path.join(out, "summary.md"), "w").write(text)
print(text)
PY
