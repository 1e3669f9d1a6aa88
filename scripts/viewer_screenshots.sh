#!/bin/bash
# Screenshots of the real Rerun viewer for docs/ (the pictures of docs/viewer.md).
#
#   apt-get install -y xvfb mesa-vulkan-drivers imagemagick xdotool
#   bash scripts/viewer_screenshots.sh [OUT_DIR]      # default docs/
#
# Records five manipulator runs (C1; a circle; motor 1 off at 5 s, detected; noise; the
# whole robot of docs/real-robot.md, 8 s of it), opens each in the viewer on a virtual
# display (Xvfb :99, 1600x1000), waits until it has played to the end and stopped, drags
# the time cursor to about the middle of the run (not for the whole robot: its end, after
# the fault), and saves the screen, 1200 px wide. WAIT_S (default 90; 150 for the fault
# run) is how long it waits: on a software rasterizer it loads about 10 MB in two minutes,
# and the fault run's dead chain, logged last, is missing from a screenshot taken too
# early. ONLY=NAME makes one picture.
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
  "view_real_robot|--reference circle:0.03,0.5 --x0 0,0,0,0 --fault motor1:off@5 --fault-mode detect --duration 8 --rms-window 6,8 --encoder 65536 --estimator kalman --model-error 20 --seed 3 --payload 0.5@3 --torque-limit 0.5 --adapt-guard projection"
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
  wait_s=${WAIT_S:-90}
  if [ "$name" = view_fault_motor1 ]; then wait_s=${WAIT_S:-150}; fi
  sleep "$wait_s"
  # no click on play/pause: it toggles, and restarted playback when the viewer had already
  # played to the end; after WAIT_S (longer than the load and the 20 s of playback) the
  # viewer has stopped at the end, and dragging the cursor moves it without playing
  x=$([ "$name" = view_fault_motor1 ] && echo 1000 || echo 850)
  if [ "$name" != view_real_robot ]; then
    DISPLAY=:99 xdotool mousemove $x 985 mousedown 1 sleep 0.5 mousemove $((x + 5)) 985 \
      sleep 0.5 mousemove $((x + 10)) 985 sleep 0.5 mouseup 1   # drag the time cursor
  fi
  DISPLAY=:99 xdotool mousemove 1599 600                   # no tooltip
  sleep 3
  DISPLAY=:99 import -window root "$tmp/$name.png"
  kill -- -"$viewer" 2>/dev/null || true
  sleep 1
  convert "$tmp/$name.png" -resize 1200x -strip -colors 256 "PNG8:$out/$name.png"
  echo "wrote $out/$name.png"
done
