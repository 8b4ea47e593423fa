"""The FRI bridge without ROS: the UDP remote loop, the command guard and the compliance policy.

* :mod:`~vm_fri_mock.bridge.remote` -- :class:`FriRemote`, the receive/answer thread of one arm (one
  KRC: a second source holds the arm; the declared cycle checked against the arrival rate).
* :mod:`~vm_fri_mock.bridge.remote_process` -- :class:`RemoteProcess`, that thread in a process of
  its own (the bridge node's: no GIL shared with rclpy).
* :mod:`~vm_fri_mock.bridge.command_guard` -- :class:`CommandGuard`, velocity -> safe position, and
  the limits' bounds.
* :mod:`~vm_fri_mock.bridge.compliance` -- :class:`CompliancePolicy`, experiment 1's stiffness drop/ramp.

The ROS node (vm_fri_mock.fri_bridge_node) only converts and publishes.
"""

from vm_fri_mock.bridge.command_guard import CommandGuard, check_velocity, check_within_robot, robot_limits
from vm_fri_mock.bridge.compliance import CompliancePolicy
from vm_fri_mock.bridge.errors import BridgeConfigError, BridgeError, CommandRejectedError, RemoteProcessError
from vm_fri_mock.bridge.remote import Cycle, FriRemote, KrlHandshake, RemoteConfig, RemoteStatus
from vm_fri_mock.bridge.remote_process import CycleRecord, RemoteProcess

__all__ = ['BridgeConfigError', 'BridgeError', 'CommandGuard', 'CommandRejectedError', 'CompliancePolicy',
           'Cycle', 'CycleRecord', 'FriRemote', 'KrlHandshake', 'RemoteConfig', 'RemoteProcess',
           'RemoteProcessError', 'RemoteStatus', 'check_velocity', 'check_within_robot', 'robot_limits']
