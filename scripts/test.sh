#!/usr/bin/env bash
# Set up .venv/ (if needed) and run every test. Extra arguments go to pytest.
set -euo pipefail
repo=$(cd "$(dirname "$0")/.." && pwd)
"$repo/scripts/setup-venv.sh"
cd "$repo"
exec .venv/bin/python -m pytest "$@"
