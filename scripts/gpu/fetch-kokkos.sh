#!/usr/bin/env bash
# Fetch Kokkos 3.4.01 (packages/kokkos of Debian bookworm's `trilinos` 13.2.0 source
# package, the only Kokkos source reachable from the project's machines), apply the
# project's patch for nvcc 13 / sm_90 (kokkos-3.4.01-cuda13.patch, ARCHITECTURE.md §7) and
# leave
#     $FRACH2_GPU_DIR/kokkos-3.4.01-src/          the patched source tree
#     $FRACH2_GPU_DIR/kokkos-3.4.01-src.tar.gz    the same tree, for `carry` to the GPU
# where FRACH2_GPU_DIR defaults to <repo>/.gpu (ignored by git).
#
# Idempotent: a tree whose stamp matches the patch is kept; else, if the tarball exists
# and holds a matching stamp, it is unpacked (no network needed: this is what happens
# on the GPU machine); else the source is downloaded with apt (Debian, needs root the
# first time to add a deb-src line for bookworm) and the orig tarball is checked
# against its SHA-256.
#
# Environment:
#   FRACH2_GPU_DIR          output folder (default <repo>/.gpu)
#   FRACH2_TRILINOS_ORIG    an already downloaded trilinos_13.2.0.orig.tar.gz (skips apt)
#   FRACH2_KEEP_DOWNLOAD=1  keep the downloaded orig tarball in $FRACH2_GPU_DIR/download
#
#   fetch-kokkos.sh --orig  only download and check the orig tarball into $FRACH2_GPU_DIR/download
set -euo pipefail

here="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)"
repo="$(cd "$here/../.." && pwd)"
gpu_dir="${FRACH2_GPU_DIR:-$repo/.gpu}"
patch_file="$here/kokkos-3.4.01-cuda13.patch"
src="$gpu_dir/kokkos-3.4.01-src"
tarball="$gpu_dir/kokkos-3.4.01-src.tar.gz"
orig_name="trilinos_13.2.0.orig.tar.gz"
orig_sha256="0ddb47784ba7b8a6b9a07a4822b33be508feb4ccd54301b2a5d10c9e54524b90"
orig_topdir="Trilinos-trilinos-release-13-2-0"

log() { echo "[fetch-kokkos] $*"; }
die() { echo "[fetch-kokkos] ERROR: $*" >&2; exit 1; }

patch_sha="$(sha256sum "$patch_file" | cut -d' ' -f1)"
stamp_ok() { [[ -f "$1/.frach2-patch.sha256" ]] && [[ "$(cat "$1/.frach2-patch.sha256")" == "$patch_sha" ]]; }

mkdir -p "$gpu_dir"

make_tarball() {
  # Deterministic tarball of the patched tree (GNU tar).
  local tmp="$tarball.tmp.$$"
  tar --sort=name --mtime='2021-05-20 00:00Z' --owner=0 --group=0 --numeric-owner \
      -C "$gpu_dir" -czf "$tmp" "$(basename "$src")"
  mv -f "$tmp" "$tarball"
  log "tarball $tarball ($(du -h "$tarball" | cut -f1))"
}

# --orig: only the checked orig tarball, kept as $gpu_dir/download/$orig_name (build-belos.sh).
orig_only=0
[[ "${1:-}" == "--orig" ]] && orig_only=1
if [[ $orig_only == 1 && -f "$gpu_dir/download/$orig_name" ]]; then
  echo "$orig_sha256  $gpu_dir/download/$orig_name" | sha256sum -c --quiet - || die "SHA-256 mismatch for $gpu_dir/download/$orig_name"
  exit 0
fi

# 1. Already there.
if [[ $orig_only == 0 ]] && stamp_ok "$src"; then
  log "patched source up to date: $src"
  [[ -f "$tarball" ]] || make_tarball
  exit 0
fi

# 2. From the tarball (GPU machine: no network).
if [[ $orig_only == 0 && -f "$tarball" ]]; then
  tmpx="$(mktemp -d "$gpu_dir/.unpack.XXXXXX")"
  tar -C "$tmpx" -xzf "$tarball"
  if stamp_ok "$tmpx/$(basename "$src")"; then
    rm -rf "$src"
    mv "$tmpx/$(basename "$src")" "$src"
    rm -rf "$tmpx"
    log "unpacked $tarball -> $src"
    exit 0
  fi
  rm -rf "$tmpx"
  log "tarball $tarball does not match the current patch: rebuilding it"
fi

# 3. Download (Debian).
work="$(mktemp -d "${TMPDIR:-/tmp}/frach2-kokkos.XXXXXX")"
trap 'rm -rf "$work"' EXIT
orig="${FRACH2_TRILINOS_ORIG:-}"
if [[ -z "$orig" && -f "$gpu_dir/download/$orig_name" ]]; then
  orig="$gpu_dir/download/$orig_name"
fi
if [[ -z "$orig" ]]; then
  command -v apt-get >/dev/null || die "no apt-get: set FRACH2_TRILINOS_ORIG or carry $tarball"
  # Is there a deb-src entry for bookworm main already?
  have_src=0
  if grep -rqsE '^[[:space:]]*deb-src[[:space:]].*[[:space:]]bookworm[[:space:]].*main' \
        /etc/apt/sources.list /etc/apt/sources.list.d/*.list 2>/dev/null; then have_src=1; fi
  for f in /etc/apt/sources.list.d/*.sources; do
    [[ -f "$f" ]] || continue
    # deb822 stanza with Types: deb-src and Suites containing bookworm
    if awk 'BEGIN{RS="";FS="\n"} /Types:[^\n]*deb-src/ && /Suites:[^\n]*bookworm([[:space:]]|$)/ {f=1} END{exit !f}' "$f"; then
      have_src=1
    fi
  done
  if [[ $have_src == 0 ]]; then
    [[ $(id -u) == 0 ]] || die "need a deb-src line for bookworm; run once as root"
    # Mirror the URI form of the existing (deb822) Debian sources.
    cat > /etc/apt/sources.list.d/frach2-debsrc.sources <<'EOF'
Types: deb-src
URIs: http://deb.debian.org/debian
Suites: bookworm
Components: main
Signed-By: /usr/share/keyrings/debian-archive-keyring.gpg
EOF
    log "added /etc/apt/sources.list.d/frach2-debsrc.sources"
    apt-get update -qq
  elif ! apt-cache showsrc trilinos >/dev/null 2>&1 || [[ -z "$(apt-cache showsrc trilinos 2>/dev/null)" ]]; then
    apt-get update -qq
  fi
  log "apt-get source --download-only trilinos"
  ( cd "$work" && apt-get source -qq --download-only trilinos 2>&1 | grep -v '^W: Download is performed unsandboxed' || true )
  orig="$work/$orig_name"
  [[ -f "$orig" ]] || die "download failed ($orig missing)"
fi
echo "$orig_sha256  $orig" | sha256sum -c --quiet - || die "SHA-256 mismatch for $orig"
if [[ ( "${FRACH2_KEEP_DOWNLOAD:-0}" == 1 || $orig_only == 1 ) && "$orig" != "$gpu_dir/download/$orig_name" ]]; then
  mkdir -p "$gpu_dir/download" && cp -f "$orig" "$gpu_dir/download/$orig_name"
fi
if [[ $orig_only == 1 ]]; then
  log "orig tarball: $gpu_dir/download/$orig_name"
  exit 0
fi

log "extracting packages/kokkos"
tar -C "$work" -xzf "$orig" "$orig_topdir/packages/kokkos"
kk="$work/$orig_topdir/packages/kokkos"
grep -q '3.4.01' "$kk/master_history.txt" || die "unexpected Kokkos version in $orig"
log "applying $(basename "$patch_file")"
( cd "$kk" && patch -p1 -s --no-backup-if-mismatch < "$patch_file" )
echo "$patch_sha" > "$kk/.frach2-patch.sha256"
rm -rf "$src"
mv "$kk" "$src"
log "patched source: $src"
make_tarball
