"""The three packages build with colcon (from PyPI) and land where ``ros2 run`` looks."""

from __future__ import annotations

import os
import pathlib
import subprocess
import sys
import xml.etree.ElementTree as ET

import pytest

from conftest import REPO

PACKAGES = ('vm_msgs_py', 'vm_control', 'vm_fri_mock')
COLCON = pathlib.Path(sys.executable).parent / 'colcon'


@pytest.fixture(scope='module')
def colcon_install(tmp_path_factory) -> pathlib.Path:
    ws = tmp_path_factory.mktemp('colcon_ws')
    result = subprocess.run(
        [str(COLCON), '--log-base', str(ws / 'log'), 'build', '--base-paths', str(REPO / 'src'),
         '--build-base', str(ws / 'build'), '--install-base', str(ws / 'install')],
        cwd=ws, capture_output=True, text=True, timeout=300)
    assert result.returncode == 0, result.stdout + result.stderr
    assert '3 packages finished' in result.stdout, result.stdout
    return ws / 'install'


def _installed_env(install: pathlib.Path) -> dict[str, str]:
    """The environment `source install/setup.bash` gives, for the python parts."""
    site = [str(install / p / 'lib' / f'python{sys.version_info.major}.{sys.version_info.minor}' / 'site-packages')
            for p in PACKAGES]
    env = dict(os.environ, PYTHONPATH=os.pathsep.join(site))
    env.pop('VM_CONFIG_DIR', None)
    return env


@pytest.mark.parametrize('package', PACKAGES)
def test_package_manifest_is_format_3_ament_python(package):
    root = ET.parse(REPO / 'src' / package / 'package.xml').getroot()
    assert root.get('format') == '3'
    assert root.findtext('name') == package
    assert root.find('export/build_type').text == 'ament_python'
    assert (REPO / 'src' / package / 'resource' / package).is_file()
    cfg = (REPO / 'src' / package / 'setup.cfg').read_text()
    assert f'script_dir=$base/lib/{package}' in cfg and f'install_scripts=$base/lib/{package}' in cfg


@pytest.mark.parametrize('package', PACKAGES)
def test_colcon_installs_manifest_and_index_marker(colcon_install, package):
    assert (colcon_install / package / 'share' / package / 'package.xml').is_file()
    assert (colcon_install / package / 'share' / 'ament_index' / 'resource_index' / 'packages' / package).is_file()


def test_console_scripts_are_where_ros2_run_looks(colcon_install):
    vm_sim = colcon_install / 'vm_control' / 'lib' / 'vm_control' / 'vm-sim'
    assert vm_sim.is_file() and os.access(vm_sim, os.X_OK)
    assert not (colcon_install / 'vm_control' / 'bin' / 'vm-sim').exists()


def test_installed_vm_sim_runs_on_installed_config(colcon_install, tmp_path):
    """`ros2 run vm_control vm-sim` equivalent, with the scenario and URDFs from share/."""
    share_config = colcon_install / 'vm_control' / 'share' / 'vm_control' / 'config'
    scenario = share_config / 'scenarios' / 'sim_lwr_pa10_mobile.yaml'
    assert (share_config / 'robots' / 'lwr4.urdf').is_file()
    exe = colcon_install / 'vm_control' / 'lib' / 'vm_control' / 'vm-sim'
    result = subprocess.run([str(exe), str(scenario), '--duration', '0.2', '--out', str(tmp_path / 'out'), '--quiet'],
                            cwd=tmp_path, env=_installed_env(colcon_install), capture_output=True, text=True,
                            timeout=120)
    assert result.returncode == 0, result.stderr
    assert (tmp_path / 'out' / 'metrics.json').is_file()
    probe = subprocess.run([sys.executable, '-c', 'import vm_control.robots as r; print(r.ROBOTS_DIR)'],
                           cwd=tmp_path, env=_installed_env(colcon_install), capture_output=True, text=True)
    assert pathlib.Path(probe.stdout.strip()) == share_config / 'robots'
