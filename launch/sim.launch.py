"""
Launch the simulated stack on a scenario (stock ROS 2 Jazzy).

``ros2 launch vdc_mm_control sim.launch.py [scenario:=paper_scenario.yaml] [stack:=...]``.

The node list and parameter files come from the same stack description as ``vdc_stack`` and
``vdc_run_scenario`` (vdc_mm_control.tools.stack_description), so the two cannot drift apart.
"""

from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument, OpaqueFunction
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import Node


def _nodes(context, *args, **kwargs):
    from vdc_mm_control.tools.stack_description import load_stack
    stack = LaunchConfiguration('stack').perform(context)
    scenario = LaunchConfiguration('scenario').perform(context)
    return [Node(package='vdc_mm_control', executable=entry.executable,
                 name=entry.executable, output='screen', arguments=entry.arguments,
                 parameters=entry.param_files)
            for entry in load_stack(stack, scenario or None)]


def generate_launch_description():
    """Declare the arguments and the nodes of the stack."""
    return LaunchDescription([
        DeclareLaunchArgument('stack', default_value='sim_stack.yaml',
                              description='stack description (path or name in config/)'),
        DeclareLaunchArgument('scenario', default_value='paper_scenario.yaml',
                              description='scenario parameter file (path or name in config/)'),
        OpaqueFunction(function=_nodes),
    ])
