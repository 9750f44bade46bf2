"""Paper 001, Sec. 4.1: rehab4 reaches from q(0) to x_d, in the sim, with one of three controllers.

Start (a sourced ROS 2 Jazzy workspace with the exo packages built):

    ros2 launch exo_description paper001_reach.launch.py                        # VSDH, Eq. 19
    ros2 launch exo_description paper001_reach.launch.py lambda_mode:=none      # VSDH, Eq. 51
    ros2 launch exo_description paper001_reach.launch.py law:=computed_torque   # SNDF, Eq. 50

Arguments: `law` (vsdh | computed_torque | pd_gravity | position: the joint_controller law),
`lambda_mode` (constraint | none | penalty | constant: the VSDH plane term; paper 001 compares
constraint, Eq. 19, with none, Eq. 51), `record` and `bag`. The planner (SNDF) is
started only when law is not vsdh, as in `make demo`: VSDH steers straight to `goal_point`.
Every other parameter comes from share/exo_description/config/scenarios/paper001_reach.yaml,
the file `make demo` uses too.

Nothing moves until the bridge is enabled and a goal arrives:

    ros2 service call /hardware_bridge/enable std_srvs/srv/Trigger
    # VSDH: the Cartesian target x_d [m] on goal_point
    ros2 topic pub --once /goal_point geometry_msgs/msg/PointStamped \\
        "{point: {x: 0.4989, y: 0.0887, z: -0.3229}}"
    # SNDF + computed torque: q(inf) = (-60, 100, -20, 45) deg on goal_joint
    ros2 topic pub --once /goal_joint sensor_msgs/msg/JointState \\
        "{name: [shoulder_abduction, shoulder_flexion, shoulder_rotation, elbow_flexion],
          position: [-1.0472, 1.7453, -0.3491, 0.7854]}"
"""
from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument
from launch.conditions import IfCondition
from launch.substitutions import LaunchConfiguration, PathJoinSubstitution, PythonExpression
from exo_description.launching import required_node
from launch_ros.parameter_descriptions import ParameterValue
from launch_ros.substitutions import FindPackageShare

SCENARIO = 'paper001_reach'
RECORD_TOPICS = ['joint_states', 'joint_command', 'joint_trajectory', 'planned_path',
                 'diagnostics']


def generate_launch_description() -> LaunchDescription:
    params = PathJoinSubstitution(
        [FindPackageShare('exo_description'), 'config', 'scenarios', SCENARIO + '.yaml'])
    law = LaunchConfiguration('law')
    return LaunchDescription([
        DeclareLaunchArgument('law', default_value='vsdh',
                              choices=['vsdh', 'computed_torque', 'pd_gravity', 'position'],
                              description='joint_controller law'),
        DeclareLaunchArgument('lambda_mode', default_value='constraint',
                              choices=['constraint', 'none', 'penalty', 'constant'],
                              description='VSDH with (Eq. 19) or without (Eq. 51) the plane '
                                          'constraint'),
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
                      parameters=[params, {
                          'law': ParameterValue(law, value_type=str),
                          'vsdh.lambda_mode': ParameterValue(LaunchConfiguration('lambda_mode'),
                                                             value_type=str)}],
                      output='screen'),
        required_node(package='exo_planner', executable='planner', name='planner',
                      parameters=[params], output='screen',
                      condition=IfCondition(PythonExpression(["'", law, "' != 'vsdh'"]))),
        required_node(package='exo_msgs_py', executable='bag_record', name='bag_record',
                      arguments=['-o', LaunchConfiguration('bag'), *RECORD_TOPICS],
                      condition=IfCondition(LaunchConfiguration('record')), output='screen'),
    ])
