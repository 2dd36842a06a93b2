#!/usr/bin/env bash
# Renders the figures of the README's "A sea that fights back" section into
# docs/world/ (issue 15): one frame per clutter level, the net as it is, the
# collar, the tether, a frame with no cage in view, the commercial pen and
# each sensor fault. Usage: tools/world_figures.sh [path/to/netinspect]
set -euo pipefail
B=${1:-target/release/netinspect}
D=docs/world
mkdir -p "$D"
# 2.5 m from the posts, facing the centre, 2 m deep, 60 s into a mission.
P=21.1,0,2,0
r() { "$B" render --time 60 "$@" >/dev/null; }
for lv in none typical heavy; do
  r --pose=$P --clutter $lv --out $D/clutter_$lv.png
done
r --pose=$P --clutter heavy --no-structure --out $D/no_cage_heavy.png
r --pose=$P --scenario R1 --clutter none --out $D/net_texture_fouling.png
r --pose=$P --scenario T5 --set environment.current_ned_mps=[0.0,0.5] \
  --set pen.drift_m_per_mps2=10 --set pen.lift_per_mps2=2 --out $D/net_current_0.5mps.png
r --pose=21.1,0,1.2,0 --scenario R1 --clutter none --out $D/collar_1.2m_deep.png
r --pose=21.1,0,2,0 --clutter typical --set clutter.fish_outside_per_100m=0 \
  --velocity=-0.3,0.05,0 --out $D/tether_backing_up.png
r --pose=23.3,0,5,0 --scenario pen50 --out $D/pen50_1.5m.png
r --pose=13.3,0,5,0 --scenario pen50 --out $D/pen50_approach_10m.png
# Sensor faults (as `--fault KIND:frames@…` applies them), on the T1 frame.
for k in saturate blank beams interference; do
  r --pose=$P --sensor-fault $k --out $D/fault_$k.png
done
# Seabed inside the vertical beam: 0.8 m below the sonar (reached from 9 m).
r --pose=$P --set scene.seabed_depth_m=2.8 --set scene.seabed_reflectivity=0.3 --out $D/seabed_2.8m.png
