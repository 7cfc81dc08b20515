#!/usr/bin/env bash
# README command 1: install the Debian packages, configure, build, and run frach2 on
# its default problem (Case 2 steady, alpha = 1.5, Nx = 81, dense operator, Belos CG).
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/install-deps.sh
bash scripts/build.sh
mkdir -p out
cd out
../build/src/frach2 --summary frach2-summary.json
echo "outputs in $(pwd): frach2-summary.json frach2-profile.csv frach2-field.vtk frach2-field.png"
