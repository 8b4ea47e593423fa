"""Where the suite's config/ lives: robots (vm_description), scenarios and parameter files (vm_control).

In order: ``$VM_CONFIG_DIR``; the repository's ``config/`` (source checkout, editable install);
``<prefix>/share/<package>/config`` (a colcon or pip install, where the package's setup.py puts it:
``robots/`` under vm_description, ``scenarios/`` and ``params/`` under vm_control).
"""

from __future__ import annotations

import os
import pathlib

__all__ = ['config_dir', 'find_config_dir', 'robots_dir']


def find_config_dir(module_file: str, package: str) -> pathlib.Path:
    """The config/ directory for ``package``, searched from ``module_file``, a module at its top level."""
    override = os.environ.get('VM_CONFIG_DIR')
    if override:
        return pathlib.Path(override).expanduser()
    here = pathlib.Path(module_file).resolve()
    repo_config = here.parents[3] / 'config'            # src/<package>/<package>/<module>.py
    if (repo_config / 'robots').is_dir():
        return repo_config
    for prefix in here.parents:                         # <prefix>/lib/pythonX.Y/site-packages/<package>
        share = prefix / 'share' / package / 'config'
        if share.is_dir():
            return share
    return repo_config


def config_dir() -> pathlib.Path:
    """vm_description's config/ (its ``robots/`` holds the URDFs)."""
    return find_config_dir(__file__, 'vm_description')


def robots_dir() -> pathlib.Path:
    """The directory of the robots' URDFs."""
    return config_dir() / 'robots'
