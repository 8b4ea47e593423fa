#!/usr/bin/env bash
# Set up .venv/ (if needed) and run the paper's simulation scenario end to end:
# LWR 4 on a fixed support + PA10 on the Nomad XR4000 driving a circle, winding wool.
set -euo pipefail
repo=$(cd "$(dirname "$0")/.." && pwd)
"$repo/scripts/setup-venv.sh"
cd "$repo"
out=${1:-runs/sim_lwr_pa10_mobile}
exec .venv/bin/vm-sim config/scenarios/sim_lwr_pa10_mobile.yaml --duration 60 --out "$out"
