#!/bin/bash
# Screenshots of the real Rerun viewer for docs/ (the pictures of docs/viewer.md).
#
#   apt-get install -y xvfb mesa-vulkan-drivers imagemagick xdotool
#   bash scripts/viewer_screenshots.sh [OUT_DIR]      # default docs/
#
# Records the four manipulator runs (C1; a circle; motor 1 off at 5 s, detected; noise),
# opens each in the viewer on a virtual display (Xvfb :99, 1600x1000), pauses it, drags the
# time cursor to about the middle of the run, and saves the screen, 1200 px wide. WAIT_S
# (default 60; 150 for the fault run) is how long it waits for the viewer to load a file: on
# a software rasterizer it loads about 10 MB in two minutes, and the fault run's dead chain,
# logged last, is missing from a screenshot taken too early. ONLY=NAME makes one picture.
set -euo pipefail
cd "$(dirname "$0")/.."
out=${1:-docs}
tmp=$(mktemp -d)
py=.venv/bin/python
runs=(
  "view_C1_manipulator|"
  "view_tracking_circle|--reference circle:0.03,0.5 --x0 0,0,0,0"
  "view_fault_motor1|--fault motor1:off@5 --fault-mode detect"
  "view_noise|--noise 1e-5,1e-3"
)
Xvfb :99 -screen 0 1600x1000x24 -extension Composite >/dev/null 2>&1 &
xvfb=$!
trap 'kill $xvfb 2>/dev/null || true; rm -rf "$tmp"' EXIT
sleep 2
for r in "${runs[@]}"; do
  name=${r%%|*}; args=${r#*|}
  if [ -n "${ONLY:-}" ] && [ "$ONLY" != "$name" ]; then continue; fi
  # shellcheck disable=SC2086
  $py sims/paper.py --plant manipulator --duration 20 --out "$tmp/$name.rrd" $args >/dev/null
  DISPLAY=:99 WGPU_BACKEND=vulkan setsid .venv/bin/rerun "$tmp/$name.rrd" >/dev/null 2>&1 &
  viewer=$!
  wait_s=${WAIT_S:-60}
  if [ "$name" = view_fault_motor1 ]; then wait_s=${WAIT_S:-150}; fi
  sleep "$wait_s"
  DISPLAY=:99 xdotool mousemove 27 985 click 1            # pause
  sleep 1
  x=$([ "$name" = view_fault_motor1 ] && echo 1000 || echo 850)
  DISPLAY=:99 xdotool mousemove $x 985 mousedown 1 sleep 0.5 mousemove $((x + 5)) 985 \
    sleep 0.5 mousemove $((x + 10)) 985 sleep 0.5 mouseup 1   # drag the time cursor
  DISPLAY=:99 xdotool mousemove 1599 600                   # no tooltip
  sleep 3
  DISPLAY=:99 import -window root "$tmp/$name.png"
  kill -- -"$viewer" 2>/dev/null || true
  sleep 1
  convert "$tmp/$name.png" -resize 1200x -strip -colors 256 "PNG8:$out/$name.png"
  echo "wrote $out/$name.png"
done
