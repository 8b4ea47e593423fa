"""The node fixtures of test/node_fixtures.py, each exercised once."""

from __future__ import annotations

import copy
import os
import pathlib
import time

import pytest
import yaml

from conftest import CONFIG
from node_fixtures import WaitTimeout, wait_for

HELPERS = pathlib.Path(__file__).resolve().parent / 'helpers'
_contexts: list = []


def test_session_has_a_private_domain_and_loopback_discovery(ros_domain_id):
    assert str(ros_domain_id) == os.environ['ROS_DOMAIN_ID']
    assert os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] == 'LOCALHOST'


@pytest.mark.parametrize('run', [1, 2])
def test_ros_context_is_fresh_per_test_and_shut_down_after(ros_context, ros_domain_id, run):
    import rclpy
    assert ros_context.ok() and ros_context is not rclpy.get_default_context()
    assert ros_context.get_domain_id() == ros_domain_id
    assert all(previous is not ros_context and not previous.ok() for previous in _contexts)
    _contexts.append(ros_context)


@pytest.mark.parametrize('executor', ['single', 'events'])
def test_talker_and_listener_on_one_executor_exchange_messages(ros_context, spin_nodes, executor):
    import rclpy
    from std_msgs.msg import String
    talker = rclpy.create_node('talker', context=ros_context)
    listener = rclpy.create_node('listener', context=ros_context)
    pub = talker.create_publisher(String, '/fixture_test/chatter', 10)
    talker.create_timer(0.02, lambda: pub.publish(String(data='hello')))
    heard: list[str] = []
    listener.create_subscription(String, '/fixture_test/chatter', lambda msg: heard.append(msg.data), 10)
    spinner = spin_nodes(talker, listener, executor=executor)
    assert spinner.nodes == [talker, listener]
    assert wait_for(lambda: len(heard) >= 3, 20.0, description='the listener to hear 3 messages')
    assert set(heard) == {'hello'}


def test_spin_nodes_refuses_an_unknown_executor(spin_nodes):
    with pytest.raises(ValueError, match="'single' or 'events'"):
        spin_nodes(executor='multi')


def test_wait_for_returns_the_first_truthy_value():
    values = iter([0, None, [], 'ready'])
    assert wait_for(lambda: next(values), 5.0, 0.001) == 'ready'


def test_wait_for_times_out_with_a_clear_message(wait_for):   # the fixture form
    def nothing_arrives():
        """a message that never comes"""
        return []
    start = time.monotonic()
    with pytest.raises(WaitTimeout) as info:
        wait_for(nothing_arrives, timeout_s=0.2, interval_s=0.01)
    assert time.monotonic() - start >= 0.2
    assert isinstance(info.value, AssertionError) and isinstance(info.value, TimeoutError)
    assert str(info.value) == 'timed out after 0.2 s waiting for a message that never comes (last value: [])'
    with pytest.raises(WaitTimeout, match='waiting for the bus'):
        wait_for(lambda: False, 0.05, description='the bus')


def test_vm_launch_runs_a_scenario_of_helper_nodes_and_hands_over_the_bag(vm_launch, tmp_path):
    """The listener ends the launch (required) after 200 messages at 40 Hz.

    5 s of messages: a participant that started first (the recorder) sometimes learns of a later
    one only at Fast DDS's next periodic announcement, ~3 s on (measured here).
    """
    scenario = copy.deepcopy(yaml.safe_load((CONFIG / 'scenarios' / 'exp1_dual_lwr_wool.yaml').read_text()))
    dummy = ['python', str(HELPERS / 'dummy_node.py')]
    scenario['launch'] = {
        'topics': {'/vmtest/chatter': 'std_msgs/msg/String'},
        'nodes': [
            {'name': 'talker', 'namespace': 'vmtest', 'cmd': dummy,
             'parameters': {'publish_topic': 'chatter', 'rate_hz': 40.0}},
            {'name': 'listener', 'namespace': 'vmtest', 'cmd': dummy, 'required': True,
             'parameters': {'subscribe_topic': 'chatter', 'exit_after_heard': 200}},
        ],
        'record': {'topics': ['/vmtest/chatter'],
                   'command': ['python', str(HELPERS / 'fake_recorder.py'), '--type', 'std_msgs/msg/String']},
    }
    path = tmp_path / 'tiny.yaml'
    path.write_text(yaml.safe_dump(scenario, sort_keys=False))

    run = vm_launch(path, duration_s=60.0)
    assert run.returncode == 0, run.output
    assert '[vmtest/talker] NODE /vmtest/talker' in run.output
    log = [line for line in run.output.splitlines() if line.startswith('[vm-launch] ')]
    started = [line.split()[2] for line in log if line.startswith('[vm-launch] started ')]
    assert started == ['recorder', 'vmtest/talker', 'vmtest/listener']                  # recorder first
    assert log.index('[vm-launch] nodes stopped; stopping the recorder last') > \
        log.index('[vm-launch] stopping: required vmtest/listener exited')
    bag = yaml.safe_load((run.bag / 'fake_bag.yaml').read_text())
    assert bag['finalized'] is True and bag['topics']['/vmtest/chatter'] > 0, run.output
