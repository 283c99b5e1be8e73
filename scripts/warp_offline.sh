#!/usr/bin/env bash
# Packs warp-lang (MJX-Warp's dependency) for a Linux x86-64 NVIDIA GPU machine without network
# access, in parts small enough for a size-limited copy. The wheel is ~149 MB; this keeps the
# files the GPU path needs (dropping warp/bin/warp-clang.so, Warp's CPU compiler, and the
# package's examples and tests) and compresses them with xz: ~83 MB for warp-lang 1.18.
#
#   usage: scripts/warp_offline.sh OUTDIR [PART_MB]     (PART_MB default 40)
#
# Writes OUTDIR/1/part-0, OUTDIR/2/part-1, ... and prints the command that checks and unpacks
# them on the GPU machine into a site directory (put it on PYTHONPATH). Without warp-clang.so the
# unpacked Warp has no CPU device: use it for GPU runs only (a CPU run needs the whole wheel,
# `pip install -e '.[warp]'`). The version is the one this checkout's mujoco-mjx pins.
set -euo pipefail
out=${1:?usage: scripts/warp_offline.sh OUTDIR [PART_MB]}
part_mb=${2:-40}
case $part_mb in ''|*[!0-9]*) echo "PART_MB must be a whole number of MB, not '$part_mb'"; exit 2;; esac
[ "$part_mb" -ge 1 ] || { echo "PART_MB must be at least 1"; exit 2; }
ver=$(python3 - <<'PY'
from importlib.metadata import PackageNotFoundError, requires
try:
    reqs = requires("mujoco-mjx") or []
except PackageNotFoundError:
    reqs = []
for r in reqs:
    if r.replace(" ", "").startswith("warp-lang=="):
        print(r.replace(" ", "").split("==")[1].split(";")[0])
        break
PY
)
[ -n "$ver" ] || { echo "mujoco-mjx is not installed here (or pins no warp-lang): pip install -e . first"; exit 1; }
tmp=$(mktemp -d)
trap 'rm -rf "$tmp"' EXIT
python3 -m pip download -q --no-deps --only-binary=:all: --python-version 3.12 --implementation cp \
  --platform manylinux_2_28_x86_64 --platform manylinux_2_34_x86_64 --platform manylinux_2_17_x86_64 \
  -d "$tmp/whl" "warp-lang==$ver"
mkdir -p "$tmp/site"
python3 -m zipfile -e "$tmp"/whl/warp_lang-*.whl "$tmp/site"
rm -rf "$tmp/site/warp/bin/warp-clang.so" "$tmp/site/warp/examples" "$tmp/site/warp/tests"
tar -C "$tmp/site" -cf - . | xz -6 -T0 > "$tmp/warp.tar.xz"
md5=$(md5sum "$tmp/warp.tar.xz" | cut -d' ' -f1)
rm -rf "$out" && mkdir -p "$out"
split -b "$((part_mb * 1000000))" -d -a 2 "$tmp/warp.tar.xz" "$tmp/part-"
n=0
for f in "$tmp"/part-*; do
  n=$((n + 1)); mkdir -p "$out/$n"; mv "$f" "$out/$n/"
done
du -sh "$out"/*
echo "warp-lang $ver in $n part(s). Copy every part into one folder (say /tmp/wp) on the GPU machine, then:"
echo "[ \"\$(cat /tmp/wp/part-* | md5sum | cut -d' ' -f1)\" = $md5 ] && mkdir -p /tmp/site && cat /tmp/wp/part-* | xz -d | tar x -C /tmp/site && export PYTHONPATH=/tmp/site:\$PYTHONPATH"
