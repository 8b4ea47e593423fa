"""Declaring ROS parameters so that YAML's integers are taken where a float is meant.

rclpy types a parameter by its default: declared with 0.05, a params file or ``-p`` giving ``1``
(YAML reads an integer) is refused and the node dies. Every vm node declares through
``declare``: a float parameter (or list of floats) accepts integers and gets floats back; any
other value is refused with an error naming the parameter.
"""

from __future__ import annotations

from typing import Any

from rcl_interfaces.msg import ParameterDescriptor
from rclpy.exceptions import InvalidParameterValueException
from rclpy.node import Node


def declare(node: Node, name: str, default: Any, descriptor: ParameterDescriptor | None = None) -> Any:
    """Declare ``name`` with ``default`` and return its value (floats: ints accepted, converted)."""
    floats = isinstance(default, float) or (isinstance(default, (list, tuple)) and len(default) > 0
                                            and all(isinstance(v, float) for v in default))
    if not floats:
        return node.declare_parameter(name, default, descriptor).value
    dynamic = ParameterDescriptor(dynamic_typing=True, description=descriptor.description if descriptor else '')
    value = node.declare_parameter(name, default, dynamic).value
    if isinstance(default, float):
        return _number(name, value)
    if hasattr(value, 'tolist'):
        value = value.tolist()
    if not isinstance(value, (list, tuple)):
        value = [value]                 # one number for every element, as the nodes' lists allow
    return [_number(name, v) for v in value]


def _number(name: str, value: Any) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise InvalidParameterValueException(name, value, f'{name}: expected a number, got {value!r}')
    return float(value)
