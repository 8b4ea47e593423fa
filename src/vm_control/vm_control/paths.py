"""Where the suite's config/ lives for vm_control: scenarios and parameter files.

In order: ``$VM_CONFIG_DIR``; the repository's ``config/`` (source checkout, editable install);
``<prefix>/share/vm_control/config`` (a colcon or pip install, where setup.py puts scenarios and
parameter files; the URDFs are vm_description's, see vm_description.paths).
"""

from __future__ import annotations

import pathlib

from vm_description.paths import find_config_dir


def config_dir() -> pathlib.Path:
    return find_config_dir(__file__, 'vm_control')
