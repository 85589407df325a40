#!/usr/bin/env bash
# The figures of docs/results.md: runs the commands that draw them in a scratch folder (with a
# copy of configs/ and a trust file of its own) and copies them into docs/figures/ as palette
# PNGs. Run it with the project installed (its venv active); about two minutes on 2 cores.
set -euo pipefail
cd "$(dirname "$0")/.."
repo=$PWD
work=$(mktemp -d)
trap 'rm -rf "$work"' EXIT
cp -r configs "$work/"
export PERIODIC_OC_TRUST_FILE="$work/trusted-sources"
cd "$work"

optimize configs/flat_earth.yaml --quiet
steady configs/flat_earth.yaml --line M 1 20 39
family configs/flat_family.yaml --quiet
optimize configs/spherical_direct.yaml --quiet
family configs/spherical_family.yaml --quiet
optimize configs/bioreactor.yaml --quiet
sweep configs/sweep_tmax_k.yaml

# fig SOURCE TARGET: the figure SOURCE (under the scratch folder) as TARGET (under the
# project), reduced to a 256-colour palette.
fig() {
    python - "$1" "$repo/$2" <<'EOF'
import sys
from PIL import Image
Image.open(sys.argv[1]).convert("RGB").quantize(256).save(sys.argv[2], optimize=True)
EOF
    echo "$2"
}
mkdir -p "$repo/docs/figures"
fig runs/flat_earth/figures/fig3_altitude_vs_mach.png docs/figures/flat_earth_fig3.png
fig runs/flat_earth/figures/pi_test_line.png docs/figures/pi_test_line.png
fig runs/flat_family/figures/fig1_family.png docs/figures/flat_family_fig1.png
fig runs/spherical_family/figures/fig7_family.png docs/figures/spherical_family_fig7.png
fig runs/bioreactor/figures/controls.png docs/figures/bioreactor_dilution.png
fig runs/sweep_tmax_k/figures/sweep_saving_percent.png docs/figures/sweep_saving_percent.png
