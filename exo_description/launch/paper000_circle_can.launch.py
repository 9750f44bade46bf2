"""Paper 000's experiment over CAN: the ZD circle streamed as joint positions to six EPOS4 drives.

Start (a sourced ROS 2 Jazzy workspace with the exo packages built):

    ros2 launch exo_description paper000_circle_can.launch.py              # PPM, 20 Hz stream
    ros2 launch exo_description paper000_circle_can.launch.py can.mode:=CSP

By default the drives are the bridge's in-process EPOS4 emulator on python-can's `virtual` bus
(`emulate:=true`). On a real bus (drives powered, arm supported, see the README):

    ros2 launch exo_description paper000_circle_can.launch.py \\
        can.interface:=socketcan can.channel:=can0 emulate:=false

Arguments: `can.mode` ('' = the drive table's modes, PPM; or CSP), `stream_rate_hz` (how often
the joint_controller renews the position command: 20 Hz as in the paper for PPM; the default
follows can.mode, 100 Hz for CSP as in `make demo`), `can.interface`, `can.channel`, `emulate`,
`record` and `bag`. Every other parameter comes from
share/exo_description/config/scenarios/paper000_circle_can.yaml, the file `make demo` uses too.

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

SCENARIO = 'paper000_circle_can'
RECORD_TOPICS = ['joint_states', 'joint_command', 'joint_trajectory', 'planned_path',
                 'diagnostics']


def generate_launch_description() -> LaunchDescription:
    params = PathJoinSubstitution(
        [FindPackageShare('exo_description'), 'config', 'scenarios', SCENARIO + '.yaml'])
    can_mode = LaunchConfiguration('can.mode')
    return LaunchDescription([
        DeclareLaunchArgument('can.mode', default_value='', choices=['', 'PPM', 'CSP'],
                              description="mode of every drive; '' = the drive table's (PPM)"),
        DeclareLaunchArgument(
            'stream_rate_hz', description='position command rate of the joint_controller [Hz]',
            default_value=PythonExpression(
                ["100.0 if '", can_mode, "'.upper() == 'CSP' else 20.0"])),
        DeclareLaunchArgument('can.interface', default_value='virtual',
                              description="python-can interface: 'socketcan' for a real bus"),
        DeclareLaunchArgument('can.channel', default_value='exo_demo_can',
                              description="CAN channel, e.g. 'can0'"),
        DeclareLaunchArgument('emulate', default_value='true', choices=['true', 'false'],
                              description='in-process emulated EPOS4 drives (virtual bus only)'),
        DeclareLaunchArgument('record', default_value='false', choices=['true', 'false'],
                              description='record a bag with bag_record'),
        DeclareLaunchArgument(
            'bag', description='bag folder to create (record:=true)',
            default_value=PythonExpression(
                [f"'{SCENARIO}_' + time.strftime('%Y_%m_%d-%H_%M_%S')"],
                python_modules=['time'])),
        required_node(package='exo_hardware', executable='hardware_bridge', name='hardware_bridge',
                      parameters=[params, {
                          'can.mode': ParameterValue(can_mode, value_type=str),
                          'can.interface': ParameterValue(LaunchConfiguration('can.interface'),
                                                          value_type=str),
                          'can.channel': ParameterValue(LaunchConfiguration('can.channel'),
                                                        value_type=str),
                          'emulate': ParameterValue(LaunchConfiguration('emulate'),
                                                    value_type=bool)}],
                      output='screen'),
        required_node(package='exo_controller', executable='joint_controller',
                      name='joint_controller',
                      parameters=[params, {
                          'stream_rate_hz': ParameterValue(LaunchConfiguration('stream_rate_hz'),
                                                           value_type=float)}],
                      output='screen'),
        required_node(package='exo_planner', executable='planner', name='planner',
                      parameters=[params], output='screen'),
        required_node(package='exo_msgs_py', executable='bag_record', name='bag_record',
                      arguments=['-o', LaunchConfiguration('bag'), *RECORD_TOPICS],
                      condition=IfCondition(LaunchConfiguration('record')), output='screen'),
    ])
