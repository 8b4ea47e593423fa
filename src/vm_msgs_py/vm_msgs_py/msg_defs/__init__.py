"""Interface definitions no wheel ships, as the .msg text their ROS 2 package installs.

Kept as Python strings (not data files) so they install with the package everywhere, with no
package_data. schemas.py uses these only when no installed ``share/<pkg>/msg/<Type>.msg`` exists,
so a full ROS 2 install's own files win.
"""

from __future__ import annotations

# ros2/geometry2 (jazzy), tf2_msgs/msg/TFMessage.msg
TF_MESSAGE = 'geometry_msgs/TransformStamped[] transforms\n'

# ros2/geometry2 (jazzy), tf2_msgs/msg/TF2Error.msg
TF2_ERROR = """\
uint8 NO_ERROR = 0
uint8 LOOKUP_ERROR = 1
uint8 CONNECTIVITY_ERROR = 2
uint8 EXTRAPOLATION_ERROR = 3
uint8 INVALID_ARGUMENT_ERROR = 4
uint8 TIMEOUT_ERROR = 5
uint8 TRANSFORM_ERROR = 6

uint8 error
string error_string
"""

MSG_DEFS: dict[str, str] = {
    'tf2_msgs/msg/TFMessage': TF_MESSAGE,
    'tf2_msgs/msg/TF2Error': TF2_ERROR,
}
