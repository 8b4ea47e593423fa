"""``ros2 launch vm_control exp1_dual_lwr_wool.launch.py [record:=DIR] [duration:=S] [scenario:=FILE]``.

Starts the nodes of config/scenarios/exp1_dual_lwr_wool.yaml (its ``launch:`` section) with the
parameters, remappings and command lines ``vm-launch`` uses for the same file: both read the
scenario through vm_control.tools.launch_spec. Needs a full ROS 2 (launch, launch_ros); without one, run
``vm-launch config/scenarios/exp1_dual_lwr_wool.yaml``.
"""

SCENARIO = 'exp1_dual_lwr_wool'


def generate_launch_description():
    # launch and launch_ros are imported by ros2_launch_description, at launch time only
    from vm_control.tools.launch_spec import ros2_launch_description
    return ros2_launch_description(SCENARIO)
