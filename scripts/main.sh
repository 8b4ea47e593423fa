#!/usr/bin/env bash
# Set up .venv/ (if needed) and run the paper's simulation scenario end to end as the full node
# suite: KRC mock (LWR 4 + PA10-7C over FRI), one FRI bridge per arm, the Nomad XR4000 base mock
# driving a circle, the virtual-mechanism controller and the recorder; then plots and a summary.
#   bash scripts/main.sh [RUN_DIR] [DURATION_S]
set -euo pipefail
repo=$(cd "$(dirname "$0")/.." && pwd)
"$repo/scripts/setup-venv.sh"
cd "$repo"
out=${1:-runs/sim_lwr_pa10_mobile-$(date +%Y%m%d-%H%M%S)}
exec .venv/bin/vm-launch config/scenarios/sim_lwr_pa10_mobile.yaml --duration "${2:-60}" --record "$out"
