#!/usr/bin/env bash
# Installs FracH2's build dependencies from Debian 12's packages (run as root).
# Idempotent: packages already present are skipped by apt.
set -euo pipefail
PKGS=(
  build-essential cmake ninja-build pkg-config python3
  # The paper driver's figures (scripts/paper/plots.py)
  python3-matplotlib
  # Trilinos 13.2 (Tpetra, Belos, Teuchos, Kokkos).  Its CMake config files include
  # the configs of many sibling packages (Epetra, Thyra, Xpetra, ...) and HDF5, so the
  # whole -dev set is needed for find_package(Trilinos) to succeed (ARCHITECTURE.md §6).
  trilinos-all-dev libhdf5-openmpi-dev
  # Ifpack2 and MueLu (the near-field preconditioners) link Zoltan2's TPLs: the Scotch .so links.
  libscotch-dev libptscotch-dev
  libopenmpi-dev openmpi-bin
  libeigen3-dev libgsl-dev libgtest-dev zlib1g-dev
  # An optimised BLAS behind libblas.so.3 (the dense reference operator is one GEMV per apply).
  libopenblas0-pthread
  # The API reference (cmake --build build --target docs; test docs_api_reference)
  doxygen
)
missing=()
for p in "${PKGS[@]}"; do
  dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed" || missing+=("$p")
done
if [ ${#missing[@]} -eq 0 ]; then
  echo "install-deps: all Debian packages present"
  exit 0
fi
SUDO=""
[ "$(id -u)" -eq 0 ] || SUDO="sudo"
echo "install-deps: installing ${missing[*]}"
export DEBIAN_FRONTEND=noninteractive
$SUDO apt-get update -qq
$SUDO apt-get install -y -qq "${missing[@]}" > /tmp/frach2-apt.log 2>&1 || {
  tail -30 /tmp/frach2-apt.log; exit 1; }
