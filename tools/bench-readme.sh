#!/usr/bin/env bash
# Regenerates README.md's speed table (between the `bench:sim` markers) from
# `netinspect bench sim`: lockstep missions T1, T4 and pen50 (its first
# 300 s), RUNS times each (default 3), the median run's speed-up, each
# process's CPU time per sonar ping and the wall time of its barrier rounds
# (the render's, the detection's, the others). Run it on an idle machine; it says
# which machine in the table's caption.
set -euo pipefail
cd "$(dirname "$0")/.."
cargo build --release --quiet
runs="${RUNS:-3}"
table="$(./target/release/netinspect bench sim --runs "$runs" --scenario T1,T4,pen50 \
  --duration-s 300 --markdown 2>/dev/null)"
caption="Measured $(date -u +%Y-%m-%d) by \`tools/bench-readme.sh\` on $(nproc) cores ($(grep -m1 'model name' /proc/cpuinfo | cut -d: -f2 | sed 's/^ *//'))."
tmp="$(mktemp)"
awk -v table="$table" -v caption="$caption" '
  /<!-- bench:sim:begin -->/ { print; print ""; print table; print ""; print caption; print ""; skip = 1; next }
  /<!-- bench:sim:end -->/ { skip = 0 }
  !skip { print }
' README.md > "$tmp"
grep -q '<!-- bench:sim:begin -->' "$tmp" || { echo "README.md has no bench:sim markers" >&2; rm -f "$tmp"; exit 1; }
mv "$tmp" README.md
echo "README.md: speed table updated"
