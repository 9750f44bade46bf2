"""General bring-up of one arm: description_publisher, hardware_bridge, joint_controller,
planner, and the cable_allocator for the cable-driven cable4.

Start (a sourced ROS 2 Jazzy workspace with the exo packages built):

    ros2 launch exo_description bringup.launch.py robot:=rehab4                  # sim loopback
    ros2 launch exo_description bringup.launch.py robot:=cable4 cable_method:=safety
    ros2 launch exo_description bringup.launch.py robot:=industrial6 mode:=can emulate:=true \\
        law:=position                                                      # emulated EPOS4s
    ros2 launch exo_description bringup.launch.py robot:=industrial6 mode:=can law:=position \\
        can.interface:=socketcan can.channel:=can0                         # real EPOS4 drives

Drives in PPM or CSP (industrial6's drive table) follow position commands only: use
law:=position with them; torque laws need CST drives (rehab4, cable4 tables).

Arguments: `robot` (industrial6 | rehab4 | cable4), `mode` (sim | can: the bridge's backend),
`law` (joint_controller: vsdh | pd_gravity | computed_torque | position), `method` (planner:
zd | sndf | poly_nullspace; empty: poly_nullspace for cable4, paper 002's plan that keeps the
tensions feasible, else zd), `cable_method` (cable_allocator: min_norm | min_sum | safety),
`can.interface`, `can.channel`, `emulate` (mode can: in-process emulated drives on the virtual
bus), `autostart` (false: the two lifecycle nodes, hardware_bridge and joint_controller, wait
unconfigured for `ros2 lifecycle set`), `record` and `bag`. `law` and `cable_method` left
empty keep each node's per-robot defaults (the YAML files in each package's
share/<package>/config).

Every node is required: if one fails to start or exits (the bridge above all), the whole
launch shuts down. One owner per goal topic: when the controller's law is vsdh (rehab4's
default), `goal_point` is the controller's (paper 001's reach without a plan) and the planner
listens on `planner/goal_point` instead; with any other law `goal_point` is the planner's.

Nothing moves until the bridge is enabled and a goal arrives (goal_point, goal_joint or
goal_path topics, or the planner's circle):

    ros2 service call /hardware_bridge/enable std_srvs/srv/Trigger
    ros2 service call /planner/plan_circle std_srvs/srv/Trigger
    # cable4: paper 002's target x_f [m]
    ros2 topic pub --once /goal_point geometry_msgs/msg/PointStamped \\
        "{point: {x: -0.4321, y: -0.2044, z: 0.3156}}"
"""
from pathlib import Path

from ament_index_python.packages import get_package_share_directory
from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument, OpaqueFunction
from launch.conditions import IfCondition
from launch.substitutions import LaunchConfiguration, PythonExpression
from exo_description.launching import controller_law, planner_method, required_node

RECORD_TOPICS = ['joint_states', 'joint_command', 'cable_command', 'cable_states',
                 'joint_trajectory', 'planned_path', 'diagnostics']


def _nodes(context) -> list:
    """The nodes, with the optional parameters passed only when given."""
    arg = {name: LaunchConfiguration(name).perform(context)
           for name in ('robot', 'mode', 'law', 'method', 'cable_method', 'can.interface',
                        'can.channel', 'emulate')}
    robot = {'robot': arg['robot']}
    bridge = dict(robot, mode=arg['mode'])
    if arg['mode'] == 'can':
        bridge.update({'can.interface': arg['can.interface'], 'emulate': arg['emulate'] == 'true'})
        if arg['can.channel']:
            bridge['can.channel'] = arg['can.channel']

    def given(key: str, param: str) -> dict:
        return dict(robot, **({param: arg[key]} if arg[key] else {}))

    # one owner per goal topic: under law vsdh the controller takes goal_point itself, so the
    # planner's goal_point moves to planner/goal_point (goal_joint and goal_path stay its own)
    planner_goal = [('goal_point', 'planner/goal_point')] \
        if controller_law(arg['robot'], arg['law'], Path(get_package_share_directory(
            'exo_controller')) / 'config') == 'vsdh' else []

    method = planner_method(arg['robot'], arg['method'])
    planner = dict(robot, **({'method': method} if method else {}))

    return [
        required_node(package='exo_description', executable='description_publisher',
                      name='description_publisher', parameters=[robot], output='screen'),
        required_node(package='exo_hardware', executable='hardware_bridge', name='hardware_bridge',
                      parameters=[bridge], output='screen'),
        required_node(package='exo_controller', executable='joint_controller',
                      name='joint_controller',
                      parameters=[given('law', 'law')], output='screen'),
        required_node(package='exo_planner', executable='planner', name='planner',
                      parameters=[planner], remappings=planner_goal,
                      output='screen'),
        required_node(package='exo_controller', executable='cable_allocator',
                      name='cable_allocator',
                      parameters=[given('cable_method', 'method')], output='screen',
                      condition=IfCondition(
                          PythonExpression(["'", LaunchConfiguration('robot'), "' == 'cable4'"]))),
    ]


def generate_launch_description() -> LaunchDescription:
    return LaunchDescription([
        DeclareLaunchArgument('robot', default_value='rehab4',
                              choices=['industrial6', 'rehab4', 'cable4'],
                              description='robot name (exo_description)'),
        DeclareLaunchArgument('mode', default_value='sim', choices=['sim', 'can'],
                              description='bridge backend: sim loopback or EPOS4 drives over CAN'),
        DeclareLaunchArgument('law', default_value='',
                              choices=['', 'vsdh', 'pd_gravity', 'computed_torque', 'position'],
                              description="joint_controller law; '' = the robot's default"),
        DeclareLaunchArgument('method', default_value='',
                              choices=['', 'zd', 'sndf', 'poly_nullspace'],
                              description="planner method for point goals; '' = the robot's "
                                          "(poly_nullspace for cable4, else zd)"),
        DeclareLaunchArgument('cable_method', default_value='',
                              choices=['', 'min_norm', 'min_sum', 'safety'],
                              description="cable_allocator method (cable4); '' = default"),
        DeclareLaunchArgument('can.interface', default_value='virtual',
                              description="mode can: python-can interface, 'socketcan' for a "
                                          'real bus'),
        DeclareLaunchArgument('can.channel', default_value='',
                              description="mode can: CAN channel, e.g. 'can0'; '' = bridge "
                                          'default'),
        DeclareLaunchArgument('emulate', default_value='false', choices=['true', 'false'],
                              description='mode can: emulated EPOS4 drives (virtual bus only)'),
        DeclareLaunchArgument('autostart', default_value='true', choices=['true', 'false'],
                              description='the launch configures hardware_bridge (drives '
                                          'booted, DISABLED) and configures and activates '
                                          'joint_controller; false: both wait unconfigured '
                                          'for `ros2 lifecycle set`'),
        DeclareLaunchArgument('record', default_value='false', choices=['true', 'false'],
                              description='record a bag with bag_record'),
        DeclareLaunchArgument(
            'bag', description='bag folder to create (record:=true)',
            default_value=PythonExpression(
                ["'bringup_' + time.strftime('%Y_%m_%d-%H_%M_%S')"], python_modules=['time'])),
        OpaqueFunction(function=_nodes),
        required_node(package='exo_msgs_py', executable='bag_record', name='bag_record',
                      arguments=['-o', LaunchConfiguration('bag'), *RECORD_TOPICS],
                      condition=IfCondition(LaunchConfiguration('record')), output='screen'),
    ])
