"""Paper 000: industrial6 tracks the 0.10 m ZD circle in the sim, joints by computed torque.

Start (a sourced ROS 2 Jazzy workspace with the exo packages built):

    ros2 launch exo_description paper000_circle.launch.py plane:=xy pe_constraint:=false

Arguments: `plane` (xz | xy, the circle's plane), `pe_constraint` (true | false, the ZD
potential-energy row), `record` (true: also record a bag with exo_msgs_py's `bag_record`)
and `bag` (its folder). Every other parameter comes from
share/exo_description/config/scenarios/paper000_circle.yaml, the file `make demo` uses too.

Nothing moves until the bridge is enabled and the circle is requested:

    ros2 service call /hardware_bridge/enable std_srvs/srv/Trigger
    ros2 service call /planner/plan_circle std_srvs/srv/Trigger
"""
from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument
from launch.conditions import IfCondition
from launch.substitutions import LaunchConfiguration, PathJoinSubstitution, PythonExpression
from exo_description.launching import required_node
from launch_ros.parameter_descriptions import ParameterValue
from launch_ros.substitutions import FindPackageShare

SCENARIO = 'paper000_circle'
RECORD_TOPICS = ['joint_states', 'joint_command', 'joint_trajectory', 'planned_path',
                 'diagnostics']


def generate_launch_description() -> LaunchDescription:
    params = PathJoinSubstitution(
        [FindPackageShare('exo_description'), 'config', 'scenarios', SCENARIO + '.yaml'])
    plane = LaunchConfiguration('plane')
    pe_constraint = LaunchConfiguration('pe_constraint')
    return LaunchDescription([
        DeclareLaunchArgument('plane', default_value='xz', choices=['xz', 'xy'],
                              description='plane of the circle'),
        DeclareLaunchArgument('pe_constraint', default_value='true',
                              choices=['true', 'false'],
                              description='ZD with the potential-energy row (paper 000)'),
        DeclareLaunchArgument('record', default_value='false', choices=['true', 'false'],
                              description='record a bag with bag_record'),
        DeclareLaunchArgument(
            'bag', description='bag folder to create (record:=true)',
            default_value=PythonExpression(
                [f"'{SCENARIO}_' + time.strftime('%Y_%m_%d-%H_%M_%S')"],
                python_modules=['time'])),
        required_node(package='exo_hardware', executable='hardware_bridge', name='hardware_bridge',
                      parameters=[params], output='screen'),
        required_node(package='exo_controller', executable='joint_controller',
                      name='joint_controller',
                      parameters=[params], output='screen'),
        required_node(package='exo_planner', executable='planner', name='planner',
                      parameters=[params, {
                          'circle.plane': ParameterValue(plane, value_type=str),
                          'pe_constraint': ParameterValue(pe_constraint, value_type=bool)}],
                      output='screen'),
        required_node(package='exo_msgs_py', executable='bag_record', name='bag_record',
                      arguments=['-o', LaunchConfiguration('bag'), *RECORD_TOPICS],
                      condition=IfCondition(LaunchConfiguration('record')), output='screen'),
    ])
