"""The ROS 2 nodes of vm_control, each a thin adapter: messages in, the method or a tool called,
messages out. ``controller_node`` (vm-controller), ``controller_setup`` (its parameters),
``recorder_node`` (vm-record), ``player`` (vm-play), ``viz_node`` (vm-viz)."""
