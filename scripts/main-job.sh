#!/usr/bin/env bash
# The main job: a small magnetised collapse (the paper's §3 cloud, ϑ = 0, μ = 5) from the
# setup through sink formation to 1.02 t_ff, with its diagnostics and pictures. 1e4
# particles in the sphere (plus the medium) and r_acc = 5 au, the resolution tests.md P2
# suggests for smoke tests. Writes runs/collapse/{run.toml,snap_*.h5,evolution.ev,sinks.ev,
# accretion.ev,outflow.txt} and runs/collapse/figures/*.png.
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/install-deps.sh
cargo build --release
bin=target/release/lodestar
out=${1:-runs/collapse}
rm -rf "$out"
$bin setup collapse --out "$out" --n-sphere 1e4 --r-acc-au 5 --t-end 1.02 --dt-out 0.005
$bin run "$out/run.toml"
$bin analyse "$out"
last=$(ls "$out"/snap_*.h5 | tail -n 1)
$bin info "$last"
# the maps at 0.95 t_ff (before the sink) and at the end, 1.02 t_ff
$bin figures collapse --runs "$out" --times-yr 23220,24930 --half-width-au 1000 -o "$out/figures"
$bin render "$last" --project x --half-width 0.1 -o "$out/figures/column_x_end.png"
$bin render "$last" --slice y=0 --quantity beta --half-width 0.05 -o "$out/figures/beta_xz_end.png"
$bin render "$last" --slice y=0 --quantity current --half-width 0.05 -o "$out/figures/current_xz_end.png"
