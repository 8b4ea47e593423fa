#!/usr/bin/env bash
# Create .venv/ in the repo (once) and install the pinned dependencies and the four vm packages.
# Re-running is cheap: pip skips what is already satisfied.
set -euo pipefail
repo=$(cd "$(dirname "$0")/.." && pwd)
cd "$repo"
python=${PYTHON:-python3}
if [ ! -x .venv/bin/python ]; then
  echo "[setup] creating .venv with $($python --version)"
  "$python" -m venv .venv
fi
stamp=.venv/.vm-installed
if [ ! -f "$stamp" ] || [ requirements.txt -nt "$stamp" ] || [ -n "$(find src -name setup.py -newer "$stamp" -print -quit)" ]; then
  echo "[setup] installing pinned dependencies (requirements.txt)"
  .venv/bin/python -m pip install --quiet --disable-pip-version-check -r requirements.txt
  echo "[setup] installing vm_description, vm_msgs_py, vm_control, vm_fri_mock (editable)"
  .venv/bin/python -m pip install --quiet --disable-pip-version-check --no-deps --no-build-isolation \
    -e src/vm_description -e src/vm_msgs_py -e src/vm_control -e src/vm_fri_mock
  touch "$stamp"
fi
# setup.cfg puts console scripts in .venv/lib/<pkg>/ (where `ros2 run <pkg> <exe>` looks, as
# ament_python wants); link them into .venv/bin/ too so that they are on the venv's PATH.
for exe in .venv/lib/vm_*/*; do
  [ -x "$exe" ] || continue
  ln -sf "../lib/$(basename "$(dirname "$exe")")/$(basename "$exe")" ".venv/bin/$(basename "$exe")"
done
