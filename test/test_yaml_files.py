"""Scenario and other YAML files as users write them (issue 10, item 7): every number a number, no key
twice, a file that is not UTF-8 refused in one line naming it -- through vm_description.yaml_files, the
scenario loader and the command-line tools that read scenarios.
"""

from __future__ import annotations

import pathlib
import random
import re
import subprocess
import sys

import pytest
from hypothesis import given, settings, strategies as st

from conftest import CONFIG
from vm_control.errors import ConfigError
from vm_control.method.scenario import load_scenario
from vm_description.yaml_files import load_yaml, parse_yaml

SIM = CONFIG / 'scenarios' / 'sim_lwr_pa10_mobile.yaml'
BIN = pathlib.Path(sys.executable).parent


@settings(max_examples=300, deadline=None, derandomize=True)
@given(st.floats(allow_nan=False, allow_infinity=False, width=64))
def test_every_spelling_of_a_number_is_a_number(x):
    for text in (repr(x), f'{x:e}', f'{x:E}', f'{x:.3e}'.replace('e+', 'e'), f'{x:g}'):
        got = parse_yaml(f'v: {text}', 'test')['v']
        assert isinstance(got, (int, float)) and not isinstance(got, bool), text
        assert got == pytest.approx(float(text), rel=0, abs=0), text


def test_strings_stay_strings_and_yaml_keeps_its_other_types():
    got = parse_yaml('a: [2e, e5, 1.2.3, abc, yes, null, 0x10, 1_000, .inf, -.inf, "5e-2"]', 'test')['a']
    assert got[:4] == ['2e', 'e5', '1.2.3', 'abc'] and got[4] is True and got[5] is None
    assert got[6:10] == [16, 1000, float('inf'), float('-inf')] and got[10] == '5e-2'


def test_a_key_given_twice_is_refused_naming_it_and_both_lines(tmp_path):
    rng = random.Random(7)
    lines = SIM.read_text().splitlines()
    # block-mapping lines 'key: scalar' (a line inside a flow mapping spanning lines is not one)
    simple = re.compile(r'^\s*[A-Za-z_][A-Za-z0-9_]*: [^\[\]{},]+$')
    keyed = [i for i, ln in enumerate(lines) if simple.match(ln.split(' #')[0].rstrip())
             and not lines[i - 1].rstrip().endswith(',')]
    for i in rng.sample(keyed, 20):
        text = '\n'.join(lines[:i + 1] + [lines[i]] + lines[i + 1:]) + '\n'
        path = tmp_path / f'dup{i}.yaml'
        path.write_text(text)
        key = lines[i].split(':')[0].strip()
        with pytest.raises(ConfigError) as err:
            load_scenario(path)
        assert str(err.value).startswith(f'{path}: ') and f"duplicate key '{key}' (lines {i + 1} and {i + 2})" in \
            str(err.value), (i, str(err.value))


def test_bytes_that_are_not_utf8_are_one_line_naming_the_file(tmp_path):
    rng = random.Random(8)
    good = SIM.read_bytes()
    for n in range(20):
        at = rng.randrange(len(good))
        bad = good[:at] + bytes([rng.choice([0x80, 0xC3, 0xFF, 0xFE, 0xE2])]) + b'\xff' + good[at:]
        path = tmp_path / f'bad{n}.yaml'
        path.write_bytes(bad)
        with pytest.raises(ConfigError, match=rf'^{path}: not UTF-8 text: byte 0x[0-9a-f]{{2}} at line \d+'):
            load_yaml(path, 'scenario')


def _sim_with(tmp_path, name: str, old: str, new: str) -> pathlib.Path:
    text = SIM.read_text()
    assert old in text
    path = tmp_path / name
    path.write_text(text.replace(old, new, 1))
    return path


def test_the_scenario_loader_reads_numbers_as_written(tmp_path):
    sc = load_scenario(_sim_with(tmp_path, 'sci.yaml', 'radius: 0.05\n', 'radius: 5e-2\n'))
    assert sc.trajectory.radius == 0.05


@pytest.mark.parametrize('tool', ['vm-sim', 'vm-launch', 'vm-controller'])
def test_the_tools_say_what_is_wrong_with_a_file_in_one_line(tmp_path, tool):
    cases = {
        'bytes': (_bin(tmp_path), 'not UTF-8 text'),
        'duplicate': (_sim_with(tmp_path, 'dup.yaml', '  rate_hz: 500\n', '  rate_hz: 500\n  rate_hz: 400\n'),
                      "duplicate key 'rate_hz'"),
        'gain': (_sim_with(tmp_path, 'gain.yaml', 'task_kp: 20.0', 'task_kp: -20.0'),
                 'controller.gains.task_kp: must be a finite value >= 0'),
        'arm1': (_sim_with(tmp_path, 'arm1.yaml', 'q_init: [0.0139,', 'q_init: [5.0,'),
                 'arms.arm1.q_init: joint a1 at 5 rad is outside the limits'),
    }
    for name, (path, needle) in cases.items():
        if tool == 'vm-sim':
            cmd = [str(BIN / 'vm-sim'), str(path), '--duration', '0.1', '--out', str(tmp_path / f'out-{name}')]
        elif tool == 'vm-launch':
            cmd = [str(BIN / 'vm-launch'), str(path), '--dry-run']
        else:
            cmd = [str(BIN / 'vm-controller'), '--ros-args', '-p', f'scenario_file:={path}']
        done = subprocess.run(cmd, capture_output=True, text=True, timeout=120)
        out = done.stdout + done.stderr
        assert done.returncode != 0 and 'Traceback' not in out, (tool, name, out[-2000:])
        assert needle in out and str(path) in out, (tool, name, out[-2000:])


def _bin(tmp_path) -> pathlib.Path:
    path = tmp_path / 'bytes.yaml'
    path.write_bytes(SIM.read_bytes().replace(b'wool winding', b'wool \xff\xfe winding', 1))
    return path
