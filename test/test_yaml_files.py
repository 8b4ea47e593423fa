"""Scenario and other YAML files as users write them (issue 10, item 7): every number a number, no key
twice, a file that is not UTF-8 refused in one line naming it; YAML 1.2's core schema, and what YAML 1.1
would read otherwise refused as ambiguous; hostile structures (400-digit integers, 5 000-deep lists, alias
bombs) one ConfigError naming source and key -- through vm_description.yaml_files, the scenario loader and
the command-line tools that read scenarios (exit code 2, one line, no traceback).
"""

from __future__ import annotations

import math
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
from vm_description.yaml_files import MAX_BYTES, load_yaml, parse_yaml

SIM = CONFIG / 'scenarios' / 'sim_lwr_pa10_mobile.yaml'
BIN = pathlib.Path(sys.executable).parent


@settings(max_examples=300, deadline=None, derandomize=True)
@given(st.floats(allow_nan=False, allow_infinity=False, width=64))
def test_every_spelling_of_a_number_is_a_number(x):
    for text in (repr(x), f'{x:e}', f'{x:E}', f'{x:.3e}'.replace('e+', 'e'), f'{x:g}'):
        if math.isinf(float(text)):            # 1.798e308, rounded up from the largest float: refused
            with pytest.raises(ConfigError, match=f"^test: v: '{text}' overflows a 64-bit float"):
                parse_yaml(f'v: {text}', 'test')
            continue
        got = parse_yaml(f'v: {text}', 'test')['v']
        assert isinstance(got, (int, float)) and not isinstance(got, bool), text
        assert got == pytest.approx(float(text), rel=0, abs=0), text


def test_strings_stay_strings_and_yaml_keeps_its_other_types():
    got = parse_yaml('a: [2e, e5, 1.2.3, abc, true, null, 0x10, 0o17, .inf, -.inf, "5e-2", "on", 2024-01-31, False]',
                     'test')['a']
    assert got[:4] == ['2e', 'e5', '1.2.3', 'abc'] and got[4] is True and got[5] is None
    assert got[6:10] == [16, 15, float('inf'), float('-inf')] and got[10:13] == ['5e-2', 'on', '2024-01-31']
    assert got[13] is False


# --- YAML 1.2, and what YAML 1.1 would read otherwise refused --------------------------------

def test_integers_follow_yaml_1_2():
    got = parse_yaml('a: [764, 0o764, 0x1F4, -12, +7, 0, -0, 9223372036854775807, !!float 5, !!str 0764]', 't')['a']
    assert got == [764, 500, 500, -12, 7, 0, 0, 2 ** 63 - 1, 5.0, '0764']
    assert all(type(v) is int for v in got[:8]) and type(got[8]) is float


AMBIGUOUS = {          # written as controller.rate_hz: how YAML 1.1 reads it, and the message's words
    '0764': 'has a leading zero: ambiguous (YAML 1.1 reads octal, YAML 1.2 decimal)',
    '0500': 'has a leading zero',
    '5_00': "'5_00' is an integer in YAML 1.1 but a string in YAML 1.2: ambiguous",
    '1:30': "'1:30' is an integer in YAML 1.1 but a string",
    '0b101': "'0b101' is an integer in YAML 1.1",
    '+0x1F': "'+0x1F' is an integer in YAML 1.1",
    '5_00.0': "'5_00.0' is a number in YAML 1.1 but a string",
    'on': "'on' is a boolean in YAML 1.1 but a string in YAML 1.2: ambiguous; write true or false",
    'yes': "'yes' is a boolean in YAML 1.1",
    'Off': "'Off' is a boolean in YAML 1.1",
    '!!int 0764': 'has a leading zero',
    '!!int 5_00': "'5_00' is not an integer in YAML 1.2",
    '!!bool yes': "'yes' is not a boolean in YAML 1.2",
    '!!binary aGk=': "tag 'tag:yaml.org,2002:binary' is not one of YAML 1.2's core schema",
    '!!python/object:os.system x': "tag 'tag:yaml.org,2002:python/object:os.system' is not one of",
    '!!str [1]': "tag 'tag:yaml.org,2002:str' on a sequence",
    '9223372036854775808': "integer '9223372036854775808' is out of the 64-bit range (|n| < 2^63",
}


@pytest.mark.parametrize('written', list(AMBIGUOUS))
def test_what_yaml_1_1_reads_otherwise_is_refused_naming_file_key_and_line(tmp_path, written):
    path = _sim_with(tmp_path, 'ambiguous.yaml', '  rate_hz: 500\n', f'  rate_hz: {written}\n')
    line = next(i for i, ln in enumerate(path.read_text().splitlines(), 1) if ln.startswith('  rate_hz:'))
    with pytest.raises(ConfigError) as err:
        load_scenario(path)
    message = str(err.value)
    assert message.startswith(f'{path}: controller.rate_hz: ') and AMBIGUOUS[written] in message, message
    assert f'(line {line}, column 12)' in message and '\n' not in message, message


def test_a_key_yaml_1_1_reads_as_a_boolean_is_refused_naming_its_place():
    with pytest.raises(ConfigError, match=r"^f.yaml: a.on: 'on' is a boolean in YAML 1.1 but a string"):
        parse_yaml('a:\n  on: 1\n', 'f.yaml')


def test_ros_booleans_only_where_asked():
    """``--set`` mirrors ``--ros-args -p``, whose parser reads yes/on/y as true: there only."""
    assert [parse_yaml(t, 'set', ros_booleans=True) for t in ('on', 'Off', 'yes', 'no', 'y', 'N', 'true')] == \
        [True, False, True, False, True, False, True]
    assert parse_yaml('"on"', 'set', ros_booleans=True) == 'on'
    with pytest.raises(ConfigError, match='has a leading zero'):
        parse_yaml('0764', 'set', ros_booleans=True)
    with pytest.raises(ConfigError, match="'on' is a boolean in YAML 1.1"):
        parse_yaml('on', 'set')


@pytest.mark.parametrize('text, where, needle', [
    ('x: &a [1, *a]\n', 'x[1]', 'alias *a inside its own anchor &a'),
    ('a: &a [1, 2, 3, 4, 5, 6, 7, 8, 9, 10]\n' + ''.join(
        f'{k}: &{k} [{", ".join([f"*{p}"] * 10)}]\n' for p, k in zip('abcde', 'bcdef')) + 'g: [*f, *f]\n',
     'f', 'more than 1000000 values with its aliases expanded'),
    ('a: ' + '[' * 5000 + ']' * 5000 + '\n', 'a[0][0][0][0]...', 'nested deeper than 64 levels'),
    ('a: ' + '{b: ' * 100 + '1' + '}' * 100 + '\n', 'a.b.b.b.b...', 'nested deeper than 64 levels'),
    ('a: ' + '-' + '9' * 5000 + '\n', 'a', 'out of the 64-bit range'),
    ('a: 1e400\n', 'a', "'1e400' overflows a 64-bit float (|x| <= 1.8e308"),
    ('a:\n  b: 1\n  b: 2\n', 'a.b', "duplicate key 'b' (lines 2 and 3)"),
])
def test_hostile_structures_are_one_line_naming_source_and_key(text, where, needle):
    with pytest.raises(ConfigError) as err:
        parse_yaml(text, 'f.yaml')
    message = str(err.value)
    assert message.startswith(f'f.yaml: {where}: ') and needle in message and len(message) < 300, message


def test_a_file_larger_than_max_bytes_is_refused_unread(tmp_path):
    path = tmp_path / 'big.yaml'
    path.write_bytes(b'#' * (MAX_BYTES + 1))
    with pytest.raises(ConfigError, match=rf'^{path}: larger than {MAX_BYTES} bytes: not a scenario'):
        load_yaml(path, 'scenario')
    assert parse_yaml('#' * 1000, 'small') is None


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
                 'controller.gains.task_kp: expected 0 to 1000 [1/s], got -20'),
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


VM_SIM_CASES = {        # the edit of the sim scenario, the key path and the words of the one-line error
    'digits': ('rate_hz: 500', 'rate_hz: ' + '9' * 400, 'controller.rate_hz', 'out of the 64-bit range'),
    'deep': ('description: ', 'description: ' + '[' * 5000 + ']' * 5000 + ' #', 'description[0]',
             'nested deeper than 64 levels'),
    'huge': ('radius: 0.10,', 'radius: 1e300,', 'arms.arm2.mobile_base.motion.radius',
             'expected 0 to 10 [m], got 1e+300'),
    'octal': ('rate_hz: 500', 'rate_hz: 0764', 'controller.rate_hz', 'has a leading zero'),
    'on': ('clockwise', 'clockwise', 'trajectory.clockwise', "'on' is a boolean in YAML 1.1"),
}


@pytest.mark.parametrize('case', list(VM_SIM_CASES))
def test_vm_sim_refuses_a_hostile_file_in_one_line_with_exit_code_2(tmp_path, case):
    old, new, key, needle = VM_SIM_CASES[case]
    if case == 'on':
        path = _sim_with(tmp_path, f'{case}.yaml', '  ramp_s: 1.0\n', '  ramp_s: 1.0\n  clockwise: on\n')
    else:
        path = _sim_with(tmp_path, f'{case}.yaml', old, new)
    done = subprocess.run([str(BIN / 'vm-sim'), str(path), '--duration', '0.1', '--out', str(tmp_path / 'out'),
                           '--quiet'], capture_output=True, text=True, timeout=120)
    assert done.returncode == 2, done.stderr[-2000:]
    lines = done.stderr.splitlines()
    assert len(lines) == 1 and 'Traceback' not in done.stderr and done.stdout == '', done.stderr[-2000:]
    assert lines[0].startswith(f'vm-sim: error: {path}: {key}') and needle in lines[0], lines[0][:500]
    assert len(lines[0]) < 400, lines[0][:500]
