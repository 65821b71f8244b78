#!/usr/bin/env bash
# Robustness of physics-driven animation (issue "Physics-driven animation", Robustness): a
# trained avatar in 10 novel motions, each with every cloth driver; per motion and driver, did
# it complete (no divergence, no NaN: `pica animate` refuses a non-finite frame and names it),
# how many frames the solver left unconverged, and the share of clothing vertices inside the
# body (`pica cloth eval` on the animation's own sequence: worst frame, mean, frames over 1%).
#
#   scripts/measure_robustness.sh RUN OUT [FRAMES]
#
# The motions are the procedural kinds at the largest amplitude the joint limits allow (1.25),
# some faster than trained (speed 1.5–2): the deep squat and the wide arm swing at 1.25 put
# the hands and thighs into the hips and each other, the self-intersections that break
# simulators on fitted bodies. Writes OUT/summary.md; reruns keep finished animations.
# Environment: PICA (the binary), DRIVERS (default "solver gnn lbs"), ANIMATE_ARGS (extra
# `pica animate` arguments, e.g. "--set solver.contact_pairing=\"carried\"").
set -euo pipefail
cd "$(dirname "$0")/.."
RUN=$1
OUT=$2
FRAMES=${3:-60}
PICA=${PICA:-target/release/pica}
read -r -a DRIVERS <<< "${DRIVERS:-solver gnn lbs}"
read -r -a EXTRA <<< "${ANIMATE_ARGS:-}"
mkdir -p "$OUT"
MOTIONS=(
  "walk 1.25 1.5" "walk 1.25 2.0" "arms 1.25 1.5" "arms 1.25 2.0" "twist 1.25 2.0"
  "squat 1.25 1.0" "squat 1.25 2.0" "turn 1.25 2.0" "heldout 1.25 1.5" "train 1.25 2.0"
)
for m in "${MOTIONS[@]}"; do
  read -r kind amp speed <<< "$m"
  for driver in "${DRIVERS[@]}"; do
    d="$OUT/$kind-a$amp-s$speed-$driver"
    if [ ! -f "$d/report.json" ] && [ ! -f "$d.failed" ]; then
      if ! "$PICA" animate "$RUN" --motion "$kind" --amplitude "$amp" --speed "$speed" \
        --frames "$FRAMES" --cloth "$driver" --no-gif --out "$d" "${EXTRA[@]}" > "$d.log" 2>&1; then
        tail -1 "$d.log" > "$d.failed"
        continue
      fi
    fi
    if [ -f "$d/sequence.npz" ] && [ ! -f "$d.eval.json" ]; then
      "$PICA" cloth eval "$d/sequence.npz" --json "$d.eval.json" > /dev/null
    fi
  done
done
python3 - "$OUT" "${DRIVERS[*]}" "${MOTIONS[@]}" <<'PY'
import json, os, sys
out, drivers, motions = sys.argv[1], sys.argv[2].split(), sys.argv[3:]
rows, ok = [], {d: 0 for d in drivers}
for m in motions:
    kind, amp, speed = m.split()
    for driver in drivers:
        d = os.path.join(out, f"{kind}-a{amp}-s{speed}-{driver}")
        if os.path.exists(d + ".failed"):
            why = open(d + ".failed").read().strip().replace("|", "/")
            rows.append(f"| {kind} ×{amp} @{speed} | {driver} | **failed**: {why[:120]} | | | | |")
            continue
        rep = json.load(open(os.path.join(d, "report.json")))
        ev = json.load(open(d + ".eval.json"))
        pen = [f["penetration_fraction"] for f in ev["frames"]]
        over = sum(p > 0.01 for p in pen)
        unconv = len(rep.get("unconverged_frames", []))
        good = over == 0
        ok[driver] += good
        rows.append(f"| {kind} ×{amp} @{speed} | {driver} | completed | {unconv} | "
                    f"{100*max(pen):.2f}% / {100*sum(pen)/len(pen):.2f}% | {over} | "
                    f"{100*max(f['max_edge_strain'] for f in ev['frames']):.0f}% |")
n = len(motions)
head = ("| motion (kind ×amplitude @speed) | driver | outcome | unconverged frames | clothing inside the body, worst / mean | frames over 1% | max edge strain |\n"
        "|---|---|---|---|---|---|---|")
tail = "\n".join(f"- {k}: {v} of {n} motions complete with every frame at most 1% inside" for k, v in ok.items())
text = head + "\n" + "\n".join(rows) + "\n\n" + tail + "\n"
open(os.path.join(out, "summary.md"), "w").write(text)
print(text)
PY
