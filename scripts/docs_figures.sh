#!/bin/bash
# Redraw the figures of docs/ from fresh runs (the screenshots: scripts/viewer_screenshots.sh).
#
#   bash scripts/docs_figures.sh [--sweep]
#
# fig1_C1_ode.png, fig2_C2_ode.png, fig3_C1_ref10.png: the paper's Fig. 1-3 on the exact ODE
# (scripts/plot_paper.py); tracking_circle_C1.png: scripts/plot_tracking.py. With --sweep also
# sweep_map.png: the robustness map of 5,000 batched ODE cases of seed 0 (minutes).
set -euo pipefail
cd "$(dirname "$0")/.."
py=.venv/bin/python
tmp=$(mktemp -d)
trap 'rm -rf "$tmp"' EXIT
$py sims/paper.py --case C1 --no-record --npz "$tmp/fig1_C1_ode" >/dev/null
$py sims/paper.py --case C2 --no-record --npz "$tmp/fig2_C2_ode" >/dev/null
$py sims/paper.py --case C1 --peer ref10-raw --no-record --npz "$tmp/fig3_C1_ref10" >/dev/null
$py scripts/plot_paper.py "$tmp/fig1_C1_ode.npz" "$tmp/fig2_C2_ode.npz" \
  "$tmp/fig3_C1_ref10.npz" --out docs
$py scripts/plot_tracking.py --out docs/tracking_circle_C1.png
if [ "${1:-}" = "--sweep" ]; then
  $py scripts/sweep.py --n 5000 --seed 0 --batch --parquet "$tmp/sweep.parquet" >/dev/null
  $py scripts/plot_sweep.py "$tmp/sweep.parquet" --out "$tmp/sweep_figs"
  cp "$tmp/sweep_figs/robustness_map.png" docs/sweep_map.png
fi
echo "docs_figures.sh: figures redrawn in docs/"
