"""Paper 002: cable4 moves from x_i to x_f on the polynomial-nullspace plan, six cables in the sim.

Start (a sourced ROS 2 Jazzy workspace with the exo packages built):

    ros2 launch exo_description paper002_cable.launch.py method:=safety

Arguments: `method` (min_norm | safety: how the cable_allocator shares the joint torques among
the cables, paper 002 Eq. 13 for safety), `record` and `bag`. Every other parameter comes from
share/exo_description/config/scenarios/paper002_cable.yaml, the file `make demo` uses too.
The arm starts at x_i; computed torque drives it along the plan and the allocator turns the
torques into tensions, which pull the sim arm.

Nothing moves until the bridge is enabled and the target x_f [m] is sent to the planner:

    ros2 service call /hardware_bridge/enable std_srvs/srv/Trigger
    ros2 topic pub --once /goal_point geometry_msgs/msg/PointStamped \\
        "{point: {x: -0.4321, y: -0.2044, z: 0.3156}}"
"""
from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument
from launch.conditions import IfCondition
from launch.substitutions import LaunchConfiguration, PathJoinSubstitution, PythonExpression
from exo_description.launching import required_node
from launch_ros.parameter_descriptions import ParameterValue
from launch_ros.substitutions import FindPackageShare

SCENARIO = 'paper002_cable'
RECORD_TOPICS = ['joint_states', 'joint_command', 'cable_command', 'cable_states',
                 'joint_trajectory', 'planned_path', 'diagnostics']


def generate_launch_description() -> LaunchDescription:
    params = PathJoinSubstitution(
        [FindPackageShare('exo_description'), 'config', 'scenarios', SCENARIO + '.yaml'])
    return LaunchDescription([
        DeclareLaunchArgument('method', default_value='min_norm',
                              choices=['min_norm', 'safety', 'min_sum'],
                              description='cable_allocator tension allocation'),
        DeclareLaunchArgument('record', default_value='false', choices=['true', 'false'],
                              description='record a bag with bag_record'),
        DeclareLaunchArgument(
            'bag', description='bag folder to create (record:=true)',
            default_value=PythonExpression(
                [f"'{SCENARIO}_' + time.strftime('%Y_%m_%d-%H_%M_%S')"],
                python_modules=['time'])),
        required_node(package='exo_hardware', executable='hardware_bridge', name='hardware_bridge',
                      parameters=[params], output='screen'),
        required_node(package='exo_controller', executable='cable_allocator',
                      name='cable_allocator',
                      parameters=[params, {
                          'method': ParameterValue(LaunchConfiguration('method'),
                                                   value_type=str)}],
                      output='screen'),
        required_node(package='exo_controller', executable='joint_controller',
                      name='joint_controller',
                      parameters=[params], output='screen'),
        required_node(package='exo_planner', executable='planner', name='planner',
                      parameters=[params], output='screen'),
        required_node(package='exo_msgs_py', executable='bag_record', name='bag_record',
                      arguments=['-o', LaunchConfiguration('bag'), *RECORD_TOPICS],
                      condition=IfCondition(LaunchConfiguration('record')), output='screen'),
    ])
