#!/usr/bin/env bash
# Run the main experiment: the paper's four-controller comparison (suite C)
# through the real ROS 2 graph, two runs at a time (each its own nodes and DDS
# domain; ROV_JOBS=1 runs them one after the other), then analyse the bags.
# Creates/reuses .venv.
#   scripts/experiment.sh [OUT_DIR]      (default: results/<timestamp>)
set -euo pipefail
source "$(dirname "$0")/env.sh"
rov_setup
cd "$ROV_ROOT"
out="${1:-results/$(date +%Y%m%d-%H%M%S)}"
rov-bringup suite C --jobs "${ROV_JOBS:-2}" --out "$out/bags"
rov-analyze "$out/bags" --out "$out/analysis"
echo "experiment outputs: $out (bags: $out/bags, report: $out/analysis/report.md)"
