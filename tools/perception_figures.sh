#!/usr/bin/env bash
# Renders the figures of the README's perception paragraphs into
# docs/perception/ (issue 16): one frame in typical clutter, 2.5 m from the
# posts, detected from a prior 5 m off (the map wrong), by the thesis's
# acquisition and by the search. Usage: tools/perception_figures.sh [path/to/netinspect]
set -euo pipefail
B=${1:-target/release/netinspect}
D=docs/perception
T=$(mktemp -d)
trap 'rm -rf "$T"' EXIT
mkdir -p "$D"
"$B" render --pose=21.1,1.5,2,-10 --clutter typical --time 40 --raw "$T/f.raw" --out "$T/f.png" >/dev/null
for a in prior search; do
  "$B" detect "$T/f.raw" --prior-center-m=9.0,-5.0 --set "detector.acquisition=\"$a\"" \
    --dump "$T/$a" --json >"$T/$a.json"
  cp "$T/$a/overlay.png" "$D/map_5m_off_acquisition_${a}.png"
done
