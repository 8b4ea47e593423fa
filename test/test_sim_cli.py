"""vm-sim (vm_control.tools.sim_cli): metrics.json and trajectories.csv of a short run, in-process and as a real
process; overrides; exit code 2 with a one-line message for bad scenarios, bad options and bad --out."""

from __future__ import annotations

import csv
import json
import math
import os
import pathlib
import subprocess
import sys

import pytest
from conftest import CONFIG

from vm_control.tools.sim_cli import main

SIM = CONFIG / 'scenarios' / 'sim_lwr_pa10_mobile.yaml'
REQUIRED_METRICS = ('task_rms_m', 'task_max_m', 'closure_max_m', 'closure_max_rad', 'steps', 'step_us_median',
                    'step_us_p99', 'min_singular_value', 'limit_violations')
VM_SIM = pathlib.Path(sys.executable).with_name('vm-sim')


def read_outputs(out: pathlib.Path) -> tuple[dict, list[str], list[list[str]]]:
    metrics = json.loads((out / 'metrics.json').read_text())
    with open(out / 'trajectories.csv', newline='') as f:
        rows = list(csv.reader(f))
    return metrics, rows[0], rows[1:]


def check_outputs(out: pathlib.Path, steps: int) -> dict:
    metrics, header, rows = read_outputs(out)
    for key in REQUIRED_METRICS:
        assert key in metrics, key
        assert isinstance(metrics[key], (int, float)) and math.isfinite(metrics[key]), (key, metrics[key])
    assert metrics['steps'] == steps and isinstance(metrics['steps'], int)
    assert metrics['non_finite_commands'] == 0
    # the header names every column, one row per control step, every value a finite number
    assert header[:4] == ['t', 'x0_ref_x', 'x0_ref_y', 'x0_ref_z']
    assert {'q0_x', 'q1_a1', 'q2_s1', 'dq1_a6', 'dq2_w2', 'task_error', 'closure_error_m', 'sigma_min'} <= set(header)
    assert len(header) == len(set(header))
    assert len(rows) == steps
    assert all(len(row) == len(header) for row in rows)
    assert all(math.isfinite(float(v)) for row in rows for v in row)
    assert float(rows[0][0]) == 0.0 and float(rows[-1][0]) == pytest.approx((steps - 1) / metrics['rate_hz'])
    return metrics


@pytest.fixture(scope='module')
def one_second_run(tmp_path_factory) -> tuple[pathlib.Path, int]:
    out = tmp_path_factory.mktemp('sim') / 'out' / 'nested'       # created if needed
    rc = main([str(SIM), '--duration', '1', '--out', str(out), '--quiet'])
    return out, rc


def test_in_process_run_writes_metrics_and_trajectories(one_second_run) -> None:
    out, rc = one_second_run
    assert rc == 0
    metrics = check_outputs(out, steps=500)                        # 1 s at 500 Hz
    assert metrics['scenario'] == 'sim_lwr_pa10_mobile' and metrics['rate_hz'] == 500.0
    assert metrics['duration_s'] == pytest.approx(1.0)
    assert metrics['priority'] == 'extended'


def test_metrics_describe_a_good_run(one_second_run) -> None:
    metrics, header, rows = read_outputs(one_second_run[0])
    assert metrics['task_rms_m'] <= metrics['task_max_m'] < 1e-4
    assert metrics['closure_max_m'] < 1e-4 and metrics['closure_max_rad'] < 1e-4
    assert metrics['limit_violations'] == 0
    assert 0.0 < metrics['step_us_median'] <= metrics['step_us_p99']
    assert metrics['min_singular_value'] > 0.0
    # the csv agrees with the metrics
    col = header.index('closure_error_m')
    assert max(float(r[col]) for r in rows) == pytest.approx(metrics['closure_max_m'], rel=1e-6)
    col = header.index('sigma_min')
    assert min(float(r[col]) for r in rows) == pytest.approx(metrics['min_singular_value'], rel=1e-6)


def test_summary_on_stdout(tmp_path, capsys) -> None:
    assert main([str(SIM), '--duration', '0.1', '--out', str(tmp_path), '--quiet']) == 0
    captured = capsys.readouterr()
    assert captured.out.startswith('sim_lwr_pa10_mobile: 50 steps at 500 Hz | task rms ')
    assert f'wrote {tmp_path / "metrics.json"} and {tmp_path / "trajectories.csv"}' in captured.out
    assert captured.err == ''                                       # --quiet: no progress bar


def test_progress_bar_goes_to_stderr(tmp_path, capsys) -> None:
    assert main([str(SIM), '--duration', '0.2', '--out', str(tmp_path)]) == 0
    err = capsys.readouterr().err
    assert '[sim_lwr_pa10_mobile]' in err and '100.0%' in err


@pytest.mark.parametrize('args, steps, priority', [(['--rate', '250'], 125, 'extended'),
                                                    (['--priority', 'strict'], 250, 'strict')])
def test_overrides(tmp_path, args: list[str], steps: int, priority: str) -> None:
    assert main([str(SIM), '--duration', '0.5', '--out', str(tmp_path), '--quiet', *args]) == 0
    metrics = check_outputs(tmp_path, steps)
    assert metrics['priority'] == priority


def test_real_process(tmp_path) -> None:
    cmd = [str(VM_SIM)] if VM_SIM.is_file() else [sys.executable, '-m', 'vm_control.tools.sim_cli']
    env = dict(os.environ, PYTHONPATH=os.pathsep.join(sys.path))
    proc = subprocess.run([*cmd, str(SIM), '--duration', '2', '--out', str(tmp_path / 'run')],
                          capture_output=True, text=True, timeout=120, env=env)
    assert proc.returncode == 0, proc.stderr
    check_outputs(tmp_path / 'run', steps=1000)
    assert 'sim_lwr_pa10_mobile: 1000 steps at 500 Hz' in proc.stdout
    assert '100.0%' in proc.stderr and 'Traceback' not in proc.stderr


# --- failures ---------------------------------------------------------------------------------

def assert_one_line_error(capsys, *fragments: str) -> str:
    err = capsys.readouterr().err
    assert err.startswith('vm-sim: error: ') and err.endswith('\n'), err
    assert err.count('\n') == 1, err
    assert 'Traceback' not in err
    for fragment in fragments:
        assert fragment in err, (fragment, err)
    return err


def test_bad_scenario_exits_2_with_one_line(tmp_path, capsys) -> None:
    bad = tmp_path / 'bad.yaml'
    bad.write_text(SIM.read_text().replace('rate_hz: 500', 'rate_hz: fast'))
    assert main([str(bad), '--duration', '1', '--out', str(tmp_path / 'out'), '--quiet']) == 2
    assert_one_line_error(capsys, str(bad), 'controller.rate_hz', "expected a number, got str 'fast'")
    assert not (tmp_path / 'out').exists()                          # nothing written


def test_missing_scenario_exits_2(tmp_path, capsys) -> None:
    assert main([str(tmp_path / 'nope.yaml'), '--out', str(tmp_path), '--quiet']) == 2
    assert_one_line_error(capsys, 'nope.yaml: cannot read scenario: No such file or directory')


def test_bad_scenario_as_a_real_process(tmp_path) -> None:
    bad = tmp_path / 'bad.yaml'
    bad.write_text(SIM.read_text() + 'typo: 1\n')
    env = dict(os.environ, PYTHONPATH=os.pathsep.join(sys.path))
    proc = subprocess.run([sys.executable, '-m', 'vm_control.tools.sim_cli', str(bad), '--out', str(tmp_path / 'o')],
                          capture_output=True, text=True, timeout=60, env=env)
    assert proc.returncode == 2
    assert proc.stderr.count('\n') == 1 and 'Traceback' not in proc.stderr
    assert proc.stderr.startswith(f"vm-sim: error: {bad}: top level: unknown key(s) ['typo']")


def test_invalid_yaml_exits_2_with_one_line(tmp_path, capsys) -> None:
    bad = tmp_path / 'bad.yaml'
    bad.write_text('name: x\narms: [unclosed\n')
    assert main([str(bad), '--out', str(tmp_path / 'o'), '--quiet']) == 2
    assert_one_line_error(capsys, str(bad), 'not valid YAML', 'line 2')


@pytest.mark.parametrize('make_out', [
    lambda tmp: tmp / 'a_file' / 'sub',               # a path through a regular file
    lambda tmp: tmp / 'a_file',                       # a regular file where the directory should be
])
def test_unwritable_out_exits_2_with_a_clear_message(tmp_path, capsys, make_out) -> None:
    (tmp_path / 'a_file').write_text('not a directory')
    out = make_out(tmp_path)
    assert main([str(SIM), '--duration', '0.05', '--out', str(out), '--quiet']) == 2
    assert_one_line_error(capsys, f'cannot write to {out}: ')


def test_read_only_out_exits_2(tmp_path, capsys) -> None:
    out = tmp_path / 'ro'
    out.mkdir()
    (out / 'metrics.json').mkdir()                     # even root cannot write a file over a directory
    assert main([str(SIM), '--duration', '0.05', '--out', str(out), '--quiet']) == 2
    assert_one_line_error(capsys, f'cannot write to {out}: Is a directory')


@pytest.mark.parametrize('args', [['--duration', '0'], ['--duration', '-1'], ['--duration', 'nan'],
                                  ['--priority', 'lexicographic'], ['--rate', 'fast']])
def test_bad_options_exit_2(tmp_path, capsys, args: list[str]) -> None:
    with pytest.raises(SystemExit) as info:
        main([str(SIM), '--out', str(tmp_path), '--quiet', *args])
    assert info.value.code == 2
    assert 'vm-sim: error: ' in capsys.readouterr().err


def test_missing_out_exits_2(capsys) -> None:
    with pytest.raises(SystemExit) as info:
        main([str(SIM)])
    assert info.value.code == 2
    assert 'the following arguments are required: --out' in capsys.readouterr().err


@pytest.mark.parametrize('rate', ['0', '-5'])
def test_bad_rate_exits_2(tmp_path, capsys, rate: str) -> None:
    code = None
    try:
        code = main([str(SIM), '--duration', '1', '--out', str(tmp_path), '--quiet', '--rate', rate])
    except SystemExit as exc:
        code = exc.code
    assert code == 2
    assert 'vm-sim: error: ' in capsys.readouterr().err


def test_duration_shorter_than_one_period(tmp_path, capsys) -> None:
    code = None
    try:
        code = main([str(SIM), '--duration', '0.0001', '--out', str(tmp_path), '--quiet'])
    except SystemExit as exc:
        code = exc.code
    assert code in (0, 2)
    if code == 0:
        assert read_outputs(tmp_path)[0]['steps'] in (0, 1)
    else:
        assert 'vm-sim: error: ' in capsys.readouterr().err
