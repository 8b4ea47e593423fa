"""vm_msgs_py.polled: a subscription the node owns in the graph but no executor services."""

from __future__ import annotations

import time

import pytest

from node_fixtures import wait_for


@pytest.mark.parametrize('executor', ['single', 'events'])
def test_no_executor_takes_it_and_the_owner_takes_every_message(ros_context, spin_nodes, executor):
    from rclpy.node import Node
    from std_msgs.msg import Float64MultiArray
    from vm_msgs_py.polled import PolledSubscription
    from vm_msgs_py.topics import qos_profile

    owner = Node('owner', context=ros_context)
    talker = Node('talker', context=ros_context)
    polled = PolledSubscription(owner, Float64MultiArray, '/polled/data', qos_profile('latest', depth=50))
    pub = talker.create_publisher(Float64MultiArray, '/polled/data', qos_profile('latest', depth=50))
    spin_nodes(owner, talker, executor=executor)       # a callback taken by the executor would raise here
    wait_for(lambda: pub.get_subscription_count() >= 1, description='discovery')
    assert talker.count_subscribers('/polled/data') == 1          # the graph sees it
    assert polled.publisher_count() == 1
    assert polled.take() is None
    before_ns = time.time_ns()
    for i in range(20):
        pub.publish(Float64MultiArray(data=[float(i)]))
    time.sleep(0.3)                                      # the executor spins meanwhile: it must not take
    got = []
    wait_for(lambda: got.extend(iter(polled.take, None)) or len(got) >= 20, description='20 messages taken')
    assert [m.msg.data[0] for m in got] == [float(i) for i in range(20)]        # all, in order
    assert all(before_ns <= m.source_ns <= m.received_ns <= time.time_ns() for m in got)
    assert polled.taken == 20 and polled.take() is None


def test_two_subscriptions_of_one_topic_each_take_every_message_and_raw_gives_the_cdr_bytes(ros_context, spin_nodes):
    from rclpy.node import Node
    from rclpy.serialization import deserialize_message
    from std_msgs.msg import Float64MultiArray
    from vm_msgs_py.polled import PolledSubscription
    from vm_msgs_py.topics import qos_profile

    owner = Node('owner', context=ros_context)
    decoded = PolledSubscription(owner, Float64MultiArray, '/polled/x', qos_profile('latest', depth=10))
    raw = PolledSubscription(owner, Float64MultiArray, '/polled/x', qos_profile('latest', depth=10), raw=True)
    pub = owner.create_publisher(Float64MultiArray, '/polled/x', qos_profile('latest', depth=10))
    spin_nodes(owner, executor='events')
    wait_for(lambda: pub.get_subscription_count() >= 2, description='discovery')
    for i in range(5):
        pub.publish(Float64MultiArray(data=[float(i)]))
    seen = []
    wait_for(lambda: seen.extend(m.msg.data[0] for m in iter(decoded.take, None)) or len(seen) >= 5,
             description='5 messages')
    assert seen == [0.0, 1.0, 2.0, 3.0, 4.0] and decoded.take() is None
    first = wait_for(raw.take, description='a raw message')
    assert isinstance(first.msg, bytes)
    assert list(deserialize_message(first.msg, Float64MultiArray).data) == [0.0]
    decoded.destroy()
    decoded.destroy()                                     # idempotent
    wait_for(lambda: pub.get_subscription_count() == 1, description='the destroyed one leaves the graph')
