"""ensure_localhost_discovery: loopback by default, explicit choices kept, said once."""

from __future__ import annotations

import os

import pytest

from vm_msgs_py import env

VAR = env.DISCOVERY_RANGE_VAR


@pytest.fixture(autouse=True)
def fresh(monkeypatch):
    """Each test starts with the variable unset and the once-per-process notice not yet given."""
    monkeypatch.delenv(VAR, raising=False)
    monkeypatch.setattr(env, '_announced', False)


class Recorder:
    """A logger stand-in with rclpy's/logging's method names."""

    def __init__(self) -> None:
        self.lines: list[tuple[str, str]] = []

    def info(self, text: str) -> None:
        self.lines.append(('info', text))

    def warning(self, text: str) -> None:
        self.lines.append(('warning', text))


def test_unset_becomes_localhost_and_is_announced_once(capsys):
    assert env.ensure_localhost_discovery() == 'LOCALHOST'
    assert os.environ[VAR] == 'LOCALHOST'
    first = capsys.readouterr().err
    assert VAR in first and 'LOCALHOST' in first
    os.environ.pop(VAR)
    assert env.ensure_localhost_discovery() == 'LOCALHOST'
    assert os.environ[VAR] == 'LOCALHOST'
    assert capsys.readouterr().err == ''


def test_empty_value_counts_as_unset(monkeypatch):
    monkeypatch.setenv(VAR, '  ')
    assert env.ensure_localhost_discovery() == 'LOCALHOST'
    assert os.environ[VAR] == 'LOCALHOST'


@pytest.mark.parametrize('value', ['SUBNET', 'OFF', 'LOCALHOST', 'SYSTEM_DEFAULT'])
def test_explicit_value_is_left_alone_silently(monkeypatch, capsys, value):
    monkeypatch.setenv(VAR, value)
    assert env.ensure_localhost_discovery() == value
    assert os.environ[VAR] == value
    assert capsys.readouterr().err == ''


def test_unknown_value_is_kept_but_warned(monkeypatch):
    monkeypatch.setenv(VAR, 'EVERYWHERE')
    log = Recorder()
    assert env.ensure_localhost_discovery(log) == 'EVERYWHERE'
    assert os.environ[VAR] == 'EVERYWHERE'
    assert log.lines and log.lines[0][0] == 'warning' and 'EVERYWHERE' in log.lines[0][1]


def test_logger_receives_the_notice_instead_of_stderr(capsys):
    log = Recorder()
    env.ensure_localhost_discovery(log)
    assert [level for level, _ in log.lines] == ['info']
    assert capsys.readouterr().err == ''


def test_rclpy_style_logger_with_warn_only(monkeypatch):
    class WarnOnly:
        def __init__(self) -> None:
            self.got: list[str] = []

        def info(self, text: str) -> None:
            self.got.append('info:' + text)

        def warn(self, text: str) -> None:
            self.got.append('warn:' + text)

    monkeypatch.setenv(VAR, 'bogus')
    log = WarnOnly()
    env.ensure_localhost_discovery(log)
    assert log.got and log.got[0].startswith('warn:')


def test_custom_environ_mapping_leaves_os_environ_untouched():
    mapping: dict[str, str] = {}
    assert env.ensure_localhost_discovery(environ=mapping) == 'LOCALHOST'
    assert mapping == {VAR: 'LOCALHOST'}
    assert VAR not in os.environ


def test_localhost_env_for_children(monkeypatch):
    child = env.localhost_env(ROS_DOMAIN_ID='57')
    assert child[VAR] == 'LOCALHOST' and child['ROS_DOMAIN_ID'] == '57'
    assert VAR not in os.environ
    assert env.localhost_env({VAR: 'SUBNET'})[VAR] == 'SUBNET'
    assert env.localhost_env({'PATH': '/bin'}) == {'PATH': '/bin', VAR: 'LOCALHOST'}
