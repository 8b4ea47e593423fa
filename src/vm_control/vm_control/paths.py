"""Where the suite's config/ lives: robots, scenarios, parameter files.

In order: ``$VM_CONFIG_DIR``; the repository's ``config/`` (source checkout, editable install);
``<prefix>/share/vm_control/config`` (a colcon or pip install, where setup.py puts it).
"""

from __future__ import annotations

import os
import pathlib

_HERE = pathlib.Path(__file__).resolve()


def config_dir() -> pathlib.Path:
    override = os.environ.get('VM_CONFIG_DIR')
    if override:
        return pathlib.Path(override).expanduser()
    repo_config = _HERE.parents[3] / 'config'          # src/vm_control/vm_control/paths.py
    if (repo_config / 'robots').is_dir():
        return repo_config
    for prefix in _HERE.parents:                        # <prefix>/lib/pythonX.Y/site-packages/vm_control
        share = prefix / 'share' / 'vm_control' / 'config'
        if share.is_dir():
            return share
    return repo_config
