#!/usr/bin/env bash
# Regenerate docs/viewer.png: the nominal run's Rerun recording as the native viewer shows it.
#
# Needs (Debian): xvfb, mesa-vulkan-drivers, libvulkan1, imagemagick, xdotool; and the project installed in .venv
# (README quick start). The viewer renders on the CPU with Mesa's lavapipe Vulkan driver on a virtual screen.
#   usage: docs/viewer_screenshot.sh [OUT.png] [TIME_S]
set -euo pipefail
cd "$(dirname "$0")/.."
out="${1:-docs/viewer.png}"
time_s="${2:-1.3}"
bin="${VENV:-.venv}/bin"
icd=/usr/share/vulkan/icd.d/lvp_icd.x86_64.json
for tool in Xvfb xdotool import; do
    command -v "$tool" >/dev/null || { echo "$0: $tool not found (apt-get install xvfb xdotool imagemagick)" >&2; exit 2; }
done
[ -f "$icd" ] || { echo "$0: $icd not found (apt-get install mesa-vulkan-drivers libvulkan1)" >&2; exit 2; }
[ -x "$bin/pam-axis" ] || { echo "$0: $bin/pam-axis not found (run the README quick start first)" >&2; exit 2; }

work="$(mktemp -d)"
display=":$((90 + RANDOM % 9))"
cleanup() {
    [ -n "${viewer:-}" ] && kill "$viewer" 2>/dev/null || true
    [ -n "${xvfb:-}" ] && kill "$xvfb" 2>/dev/null || true
    rm -rf "$work"
}
trap cleanup EXIT

"$bin/pam-axis" run nominal --out "$work/run" --save "$work/nominal.rrd" >/dev/null
# Without the Composite extension every screenshot of the viewer is black.
Xvfb "$display" -screen 0 1920x1080x24 -extension Composite >/dev/null 2>&1 &
xvfb=$!
sleep 2
DISPLAY="$display" VK_ICD_FILENAMES="$icd" WGPU_BACKEND=vulkan "$bin/rerun" --bind 127.0.0.1 \
    "$work/nominal.rrd" >"$work/viewer.log" 2>&1 &
viewer=$!
window=""
for _ in $(seq 120); do
    window="$(DISPLAY="$display" xdotool search --name Rerun 2>/dev/null | head -1 || true)"
    [ -n "$window" ] && break
    sleep 1
done
[ -n "$window" ] || { echo "$0: the viewer did not open a window (see $work/viewer.log)" >&2; exit 1; }
sleep 8  # loading the recording
DISPLAY="$display" xdotool windowmove "$window" 0 0 windowsize "$window" 1920 1080
sleep 4
# The viewer starts playing the recording: pause it (the play button, bottom left), then move the time cursor
# by clicking into the time bar, and let the views redraw.
DISPLAY="$display" xdotool mousemove 1770 1064 click 1  # the first click may only focus the window
sleep 1
DISPLAY="$display" xdotool mousemove 27 1064 click 1
sleep 1
# The time bar runs from x = 299 (t = 0) to x = 1711 (the end of the run) in a 1920 x 1080 window.
duration_s="$("$bin/python" -c 'import json, sys; print(json.load(open(sys.argv[1]))["sim_time_s"])' \
    "$work/run/metrics.json")"
x="$("$bin/python" -c 'import sys; t, d = map(float, sys.argv[1:]); print(round(299 + 1412 * t / d))' \
    "$time_s" "$duration_s")"
DISPLAY="$display" xdotool mousemove "$x" 1064 click 1
sleep 3
DISPLAY="$display" import -window root "$out"
echo "wrote $out"
