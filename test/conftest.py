"""Test session set-up: loopback-only DDS and a private ROS_DOMAIN_ID per run, before anything imports rclpy."""

from __future__ import annotations

import os
import pathlib
import random

# Network discipline: traffic stays on loopback; parallel runs do not cross-talk.
os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
os.environ.setdefault('ROS_DOMAIN_ID', str(random.SystemRandom().randint(1, 100)))

REPO = pathlib.Path(__file__).resolve().parents[1]
CONFIG = REPO / 'config'

# node fixtures (several nodes on one executor, vm-launch as a subprocess): test/node_fixtures.py
pytest_plugins = ['node_fixtures']
