#!/usr/bin/env bash
# The main job for now: the Sod shock tube (tests.md H1) end to end, as a thin periodic
# 3D slab of 73 728 particles. Writes runs/sod/snap_0000[0-4].h5, runs/sod/evolution.ev and
# the pictures runs/sod/{density,pressure,vx}.png (particles against the exact solution).
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/install-deps.sh
cargo build --release
bin=target/release/lodestar
out=${1:-runs/sod}
rm -rf "$out"
$bin setup sod --out "$out"
$bin run "$out/run.toml"
last=$(ls "$out"/snap_*.h5 | tail -n 1)
$bin info "$last"
for q in density pressure vx; do
  $bin plot "$last" --quantity "$q" -o "$out/$q.png"
done
