"""vm_msgs_py.producers: a consumer serves one producer; any other publisher on its topic is named and refused."""

from __future__ import annotations

import pytest

from node_fixtures import wait_for
from vm_msgs_py.producers import format_endpoint


@pytest.fixture
def consumer(ros_context, request):
    """A consumer node; each test on a topic of its own (an earlier test's endpoints may linger in discovery)."""
    from rclpy.node import Node
    from std_msgs.msg import Float64MultiArray
    from vm_msgs_py.topics import qos_profile

    topic = f'/{request.node.name.removeprefix("test_")[:40]}/cmd'
    node = Node('consumer', context=ros_context)
    sub = node.create_subscription(Float64MultiArray, topic, lambda _: None, qos_profile('latest'))
    yield node, sub, topic
    node.destroy_node()


def _publisher(ros_context, topic: str, name: str, namespace: str = '/'):
    from rclpy.node import Node
    from std_msgs.msg import Float64MultiArray
    from vm_msgs_py.topics import qos_profile

    node = Node(name, namespace=namespace, context=ros_context)
    return node, node.create_publisher(Float64MultiArray, topic, qos_profile('latest'))


def _settled(check, problem_start: str = '') -> str:
    """The check's verdict once it starts with ``problem_start`` ('' = accepted)."""
    said = []
    wait_for(lambda: said.append(check.check()) or (said[-1].startswith(problem_start) if problem_start
                                                      else said[-1] == ''), description=f'verdict {problem_start!r}')
    return said[-1]


def test_the_named_producer_alone_is_served_and_latched(ros_context, consumer):
    from vm_msgs_py.producers import ProducerCheck

    node, sub, topic = consumer
    check = ProducerCheck(node, sub, '/vm_controller')
    assert check.check() == f'no producer on {topic}' and not check.foreign     # a wait, not a fault
    producer, _ = _publisher(ros_context, topic, 'vm_controller')
    _settled(check)
    assert check.latched[0] == '/vm_controller'
    producer.destroy_node()
    assert f'the producer of {topic}, is gone' in _settled(check, '/vm_controller')


def test_a_second_producer_is_named_beside_the_first_and_refused_until_it_is_gone(ros_context, consumer):
    from vm_msgs_py.producers import ProducerCheck

    node, sub, topic = consumer
    check = ProducerCheck(node, sub, 'vm_controller')            # a relative name means the root namespace
    first, _ = _publisher(ros_context, topic, 'vm_controller')
    _settled(check)
    second, _ = _publisher(ros_context, topic, 'vm_controller')         # a second launch: the same name
    said = check.check()                                           # the count says so at once, graph or not
    assert said.startswith(f'2 producers on {topic}: /vm_controller (endpoint') and said.count('(endpoint') == 3
    first_gid, second_gid = (part.split(')')[0] for part in said.split('(endpoint ')[1:3])
    assert first_gid != second_gid and len(first_gid) == 47     # the whole GID (16 bytes), dotted
    assert said.endswith(f'only /vm_controller (endpoint {format_endpoint(check.latched[1])}) may publish')
    assert check.foreign
    check.refuse(3)
    assert check.refused == 3
    second.destroy_node()
    _settled(check)                                                # the latched endpoint alone again
    first.destroy_node()


def test_another_node_alone_is_not_the_producer(ros_context, consumer):
    from vm_msgs_py.producers import ProducerCheck

    node, sub, topic = consumer
    check = ProducerCheck(node, sub, '/vm_controller')
    player, _ = _publisher(ros_context, topic, 'player', '/tools')
    assert _settled(check, '/tools/player') == f'/tools/player publishes {topic}, not its producer /vm_controller'
    assert check.latched is None
    player.destroy_node()


def test_a_restarted_producer_is_a_new_endpoint_not_the_one_served(ros_context, consumer):
    from vm_msgs_py.producers import ProducerCheck

    node, sub, topic = consumer
    check = ProducerCheck(node, sub, '/vm_controller')
    first, _ = _publisher(ros_context, topic, 'vm_controller')
    _settled(check)
    first.destroy_node()
    wait_for(lambda: sub.get_publisher_count() == 0, description='the first producer gone')
    again, _ = _publisher(ros_context, topic, 'vm_controller')
    said = []
    wait_for(lambda: said.append(check.check()) or 'in place of the producer it served' in said[-1],
             description='the new endpoint refused')
    assert said[-1].endswith(f'publishes {topic} in place of the producer it served, /vm_controller '
                             f'(endpoint {format_endpoint(check.latched[1])})')   # (the graph may not name the new one yet)
    again.destroy_node()


def test_without_a_name_the_first_lone_producer_is_latched(ros_context, consumer):
    from vm_msgs_py.producers import ProducerCheck

    node, sub, topic = consumer
    check = ProducerCheck(node, sub, '')
    anyone, _ = _publisher(ros_context, topic, 'planner')
    _settled(check)
    assert check.latched[0] == '/planner'
    other, _ = _publisher(ros_context, topic, 'joystick')
    assert _settled(check, '2 producers').endswith('only /planner (endpoint ' + format_endpoint(check.latched[1]) + ') may publish')
    other.destroy_node()
    anyone.destroy_node()
