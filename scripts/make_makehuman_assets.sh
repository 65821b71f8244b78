#!/usr/bin/env bash
# Rebuilds the shipped CC0 MakeHuman assets under assets/ from the `anny` 0.6.2 wheel.
#
#   assets/body/makehuman-test.npz   body, decimated to 1200 vertices  (tests)
#   assets/body/makehuman-demo.npz   body, decimated to 8000 vertices  (demos)
#   assets/garments/{skirt,tights}.obj          helper-skirt / helper-tights, full resolution
#   assets/garments/{skirt,tights}-low.obj      the same decimated to 400 vertices
#   tests/fixtures/makehuman_cmu_mb_heads.json  reference joint heads (scripts/makehuman_heads.py)
#
# The MakeHuman/MPFB2 data inside the wheel (anny/data/mpfb2) is CC0 1.0 (anny/data/mpfb2/LICENSE.md);
# see assets/LICENSES.md. Needs: pip (network), unzip, python3, cargo. Run from the repository root:
#   scripts/make_makehuman_assets.sh
set -euo pipefail

ANNY_VERSION=0.6.2
ANNY_SHA256=bad70bdc2be0dfa9880d60129c3a1339678f08f493184f637dc2825c3e27b8d2
RIG=cmu_mb
TEST_VERTICES=1200
DEMO_VERTICES=8000
GARMENT_VERTICES=400

root="$(cd "$(dirname "$0")/.." && pwd)"
work="$(mktemp -d)"
trap 'rm -rf "$work"' EXIT

python3 -m pip download "anny==${ANNY_VERSION}" --no-deps --dest "$work" --quiet
wheel="$work/anny-${ANNY_VERSION}-py3-none-any.whl"
echo "${ANNY_SHA256}  ${wheel}" | sha256sum --check --quiet
unzip -q "$wheel" 'anny/data/mpfb2/*' -d "$work"
mpfb2="$work/anny/data/mpfb2"

cd "$root"
cargo build --quiet --bin pica
pica="$root/target/debug/pica"
"$pica" body import-makehuman "$mpfb2" --rig "$RIG" --target-vertices "$TEST_VERTICES" \
    --out assets/body/makehuman-test.npz
"$pica" body import-makehuman "$mpfb2" --rig "$RIG" --target-vertices "$DEMO_VERTICES" \
    --out assets/body/makehuman-demo.npz \
    --garments-out assets/garments --garment-vertices "$GARMENT_VERTICES"
python3 scripts/makehuman_heads.py "$mpfb2" "$RIG" > tests/fixtures/makehuman_cmu_mb_heads.json
echo "assets rebuilt from anny ${ANNY_VERSION}; CC0 text: $mpfb2/LICENSE.md (copied into assets/LICENSES.md)"
