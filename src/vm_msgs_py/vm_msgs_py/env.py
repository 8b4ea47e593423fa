"""Network discipline: DDS discovery stays on loopback unless the user explicitly says otherwise.

Every vm entry point calls :func:`ensure_localhost_discovery` before ``rclpy.init``. Fast DDS
multicasts discovery on every interface by default; with
``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST`` it sends nothing off loopback. A user spanning
several machines sets ``SUBNET`` (or ``ROS_STATIC_PEERS``) explicitly, and that choice is
left alone.
"""

from __future__ import annotations

import os
import sys
from typing import Any, Mapping, MutableMapping, Optional

DISCOVERY_RANGE_VAR = 'ROS_AUTOMATIC_DISCOVERY_RANGE'
LOCALHOST = 'LOCALHOST'
# The values rcl understands (rcl/src/rcl/discovery_options.c).
KNOWN_RANGES = ('OFF', 'LOCALHOST', 'SUBNET', 'SYSTEM_DEFAULT')

_announced = False


def ensure_localhost_discovery(logger: Optional[Any] = None,
                               environ: Optional[MutableMapping[str, str]] = None) -> str:
    """Set ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST when unset or empty; return the value in force.

    An explicit value is kept (a multi-host user sets SUBNET); an unknown one is kept too but
    warned about, since rcl would not apply it as the user meant. The first time this process
    changes the environment it says so once, through ``logger.info`` if a logger (rclpy or
    :mod:`logging`) is given, else on stderr.

    Args:
        logger: optional object with ``info`` and ``warning`` (or ``warn``) methods.
        environ: the mapping to act on; ``os.environ`` by default (tests pass their own).
    """
    global _announced
    env = os.environ if environ is None else environ
    value = env.get(DISCOVERY_RANGE_VAR, '').strip()
    if not value:
        env[DISCOVERY_RANGE_VAR] = LOCALHOST
        if not _announced:
            _announced = True
            _say(logger, 'info', f'{DISCOVERY_RANGE_VAR} was unset: set to {LOCALHOST} '
                 '(DDS discovery on loopback only; set SUBNET explicitly to span hosts)')
        return LOCALHOST
    if value.upper() not in KNOWN_RANGES:
        _say(logger, 'warning', f'{DISCOVERY_RANGE_VAR}={value!r} is not one of '
             f'{", ".join(KNOWN_RANGES)}; left as is')
    return value


def localhost_env(base: Optional[Mapping[str, str]] = None, **extra: str) -> dict[str, str]:
    """A copy of ``base`` (default ``os.environ``) with loopback discovery ensured, for children.

    Keyword arguments are added last (e.g. ``ROS_DOMAIN_ID='57'``). Nothing is announced: the
    parent has already decided.
    """
    env = dict(os.environ if base is None else base)
    if not env.get(DISCOVERY_RANGE_VAR, '').strip():
        env[DISCOVERY_RANGE_VAR] = LOCALHOST
    env.update(extra)
    return env


def _say(logger: Optional[Any], level: str, text: str) -> None:
    """Log through ``logger`` (rclpy: ``warn``/``warning``; logging: both), else to stderr."""
    if logger is None:
        print(f'[vm_msgs_py] {text}', file=sys.stderr)
        return
    method = getattr(logger, level, None) or getattr(logger, 'warn', None) or logger.info
    method(text)
