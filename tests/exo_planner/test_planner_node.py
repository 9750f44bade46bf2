"""The planner node through real processes: goals in, validated trajectories or errors out."""
import math

import numpy as np
import pytest
from diagnostic_msgs.msg import DiagnosticArray
from exo_msgs_py import qos, topics
from exo_msgs_py.conversions import (Level, arrays_to_joint_state, arrays_to_path,
                                     array_to_point_stamped, diagnostic_array_to_statuses,
                                     path_to_arrays, trajectory_to_arrays)
from geometry_msgs.msg import PointStamped
from nav_msgs.msg import Path
from sensor_msgs.msg import JointState
from std_srvs.srv import Trigger
from trajectory_msgs.msg import JointTrajectory

exo_description = pytest.importorskip('exo_description')

THETA0 = [1.2 * math.pi / 8, 1.2 * math.pi / 6, 0.0, 1.2 * math.pi / 3, -1.2 * math.pi / 6,
          1.2 * math.pi / 4]
PARAMS = {'robot': 'industrial6', 'method': 'zd', 'rate_hz': 50, 'substeps': 4, 'gamma': 100,
          'circle.duration_s': 2.0, 'circle.plane': 'xz', 'joint_state_timeout_s': 0.0}


@pytest.fixture(scope='module')
def robot():
    return exo_description.load_robot('industrial6')


class Probe:
    """Test-side publishers and recorders around one planner process."""

    def __init__(self, ros, robot):
        self.ros, self.robot = ros, robot
        node = ros.node
        self.trajs = ros.subscribe(JointTrajectory, topics.JOINT_TRAJECTORY, qos.PLAN)
        self.paths = ros.subscribe(Path, topics.PLANNED_PATH, qos.PLAN)
        self.diags = []
        self._diag_sub = node.create_subscription(DiagnosticArray, topics.DIAGNOSTICS,
                                                  self.diags.append, qos.DIAGNOSTICS)
        self.pub_state = node.create_publisher(JointState, topics.JOINT_STATES, qos.STATE)
        self.pub_joint = node.create_publisher(JointState, topics.GOAL_JOINT, qos.GOAL)
        self.pub_point = node.create_publisher(PointStamped, topics.GOAL_POINT, qos.GOAL)
        self.pub_path = node.create_publisher(Path, topics.GOAL_PATH, qos.GOAL)
        self.q = None
        node.create_timer(0.05, self._tick)

    def _tick(self):
        if self.q is not None:
            self.pub_state.publish(arrays_to_joint_state(self.robot.joint_names, self.q))

    def statuses(self):
        return [s for d in self.diags for s in diagnostic_array_to_statuses(d)
                if s.name.endswith(': plan')]

    def send(self, pub, msg, level, goal):
        """Publish a goal once the planner listens; return its diagnostics status."""
        # the planner must hear the goal and we must hear its (volatile) answer
        self.ros.wait_for(lambda: pub.get_subscription_count() > 0
                          and self._diag_sub.get_publisher_count() > 0, 30,
                          'planner subscription and diagnostics')
        seen = len(self.statuses())
        pub.publish(msg)
        st = self.ros.wait_for(
            lambda: next((s for s in self.statuses()[seen:] if s.values.get('goal') == goal),
                         None), 60, f'diagnostics for {goal}')
        assert st.level == level, st.message
        return st

    def wait_for_start(self):
        """Poll with a probe goal until the planner has a joint state (it answers each goal)."""
        if self.q is None:
            self.q = THETA0
        probe_goal = array_to_point_stamped([3.0, 3.0, 3.0])
        self.ros.wait_for(
            lambda: 'no joint state' not in self.send(self.pub_point, probe_goal, Level.ERROR,
                                                      'goal_point').message,
            60, 'the planner to receive joint_states')


@pytest.mark.ros
def test_bad_goals_get_a_logged_reason_a_diagnostics_error_and_no_trajectory(ros, robot):
    proc = ros.start('exo_planner', 'planner', params=PARAMS)
    probe = Probe(ros, robot)
    st = probe.send(probe.pub_point, array_to_point_stamped([0.3, 0.0, 0.0]), Level.ERROR,
                    'goal_point')
    assert 'no joint state' in st.message
    probe.wait_for_start()
    bad = [
        (probe.pub_point, array_to_point_stamped([3.0, 3.0, 3.0]), 'goal_point', 'reachable'),
        (probe.pub_joint, arrays_to_joint_state(robot.joint_names, [0.0] * 5 + [9.0]),
         'goal_joint', 'joint limits'),
        (probe.pub_joint, arrays_to_joint_state(['a', 'b', 'c', 'd', 'e', 'f'], [0.0] * 6),
         'goal_joint', 'unknown joint names'),
        (probe.pub_path, arrays_to_path([0.0, 1.0], [[1.0, 1.0, 1.0], [1.1, 1.0, 1.0]]),
         'goal_path', 'from the current end point'),
        # a reachable point, but in a frame the planner does not plan in
        (probe.pub_point, array_to_point_stamped(robot.end_point(np.array(THETA0)) + 0.01,
                                                 frame_id='world'), 'goal_point', "frame 'world'"),
        (probe.pub_path, arrays_to_path([0.0, 1.0], [robot.end_point(np.array(THETA0))] * 2,
                                        frame_id='map'), 'goal_path', "frame 'map'"),
    ]
    nan_goal = JointState(name=list(robot.joint_names), position=[0.0] * 5 + [float('nan')])
    bad.append((probe.pub_joint, nan_goal, 'goal_joint', 'not finite'))
    for pub, msg, goal, reason in bad:
        st = probe.send(pub, msg, Level.ERROR, goal)
        assert reason in st.message
    for _ in range(20):
        ros.spin_once(0.02)
    assert probe.trajs == [] and probe.paths == []
    assert 'rejected' in proc.log()


@pytest.mark.ros
def test_goals_give_a_validated_trajectory_its_path_and_metrics(ros, robot):
    proc = ros.start('exo_planner', 'planner', params=PARAMS)
    probe = Probe(ros, robot)
    probe.wait_for_start()
    names = robot.joint_names

    # the paper 000 circle via the ~/plan_circle service
    resp = ros.call_service(Trigger, '/planner/plan_circle', timeout_s=60)
    assert resp.success, resp.message
    ros.wait_for(lambda: probe.trajs and probe.paths, 30, 'circle trajectory')
    traj = trajectory_to_arrays(probe.trajs[-1], names)
    assert traj.velocities is not None and traj.accelerations is not None
    np.testing.assert_allclose(traj.positions[0], THETA0, atol=1e-9)
    assert traj.times_s[-1] == pytest.approx(2.0)
    path = path_to_arrays(probe.paths[-1])
    np.testing.assert_allclose(path.positions[0], robot.end_point(np.array(THETA0)), atol=1e-9)
    radius = np.linalg.norm(path.positions - (path.positions[0] - [0.10, 0, 0]), axis=1)
    np.testing.assert_allclose(radius, 0.10, atol=1e-6)
    st = [s for s in probe.statuses() if s.values.get('goal') == 'circle'][-1]
    assert st.level == Level.OK
    assert float(st.values['max_tracking_error_m']) < 1e-6
    assert float(st.values['pe_range_j']) < 1e-6
    # how many subscribers the plan went to when it was published, in the values and the text
    assert f"published to {int(st.values['subscribers'])} matched subscriber" in st.message

    # a stamped Path of waypoints: the stamps are the times
    p0 = robot.end_point(np.array(THETA0))
    pts = p0 + np.array([[0, 0, 0], [0.02, 0.0, 0.0], [0.02, 0.02, 0.0]])
    n_before = len(probe.trajs)
    probe.send(probe.pub_path, arrays_to_path([0.0, 0.7, 1.5], pts, stamp_ns=5_000_000_000),
               Level.OK, 'goal_path')
    ros.wait_for(lambda: len(probe.trajs) > n_before, 30, 'path trajectory')
    traj = trajectory_to_arrays(probe.trajs[-1], names)
    assert traj.times_s[-1] == pytest.approx(1.5)
    ends = np.array([robot.end_point(q) for q in traj.positions])
    np.testing.assert_allclose(ends[-1], pts[-1], atol=1e-6)

    # a joint target by name (reordered message) -> SNDF
    target = np.array(THETA0) + 0.2
    order = list(range(len(names)))[::-1]
    n_before = len(probe.trajs)
    probe.send(probe.pub_joint, arrays_to_joint_state([names[i] for i in order], target[order]),
               Level.OK, 'goal_joint')
    ros.wait_for(lambda: len(probe.trajs) > n_before, 30, 'joint trajectory')
    traj = trajectory_to_arrays(probe.trajs[-1], names)
    np.testing.assert_allclose(traj.positions[-1], target, atol=1e-12)
    np.testing.assert_allclose(traj.positions[0], THETA0, atol=1e-12)

    # a Cartesian point -> straight line with SNDF speed tracked by ZD
    goal = p0 + [0.0, 0.03, -0.02]
    n_before = len(probe.trajs)
    probe.send(probe.pub_point, array_to_point_stamped(goal), Level.OK, 'goal_point')
    ros.wait_for(lambda: len(probe.trajs) > n_before, 30, 'point trajectory')
    traj = trajectory_to_arrays(probe.trajs[-1], names)
    np.testing.assert_allclose(robot.end_point(traj.positions[-1]), goal, atol=1e-6)

    # an empty frame_id means base_link
    goal = p0 + [0.02, 0.0, 0.0]
    n_before = len(probe.trajs)
    probe.send(probe.pub_point, array_to_point_stamped(goal, frame_id=''), Level.OK, 'goal_point')
    ros.wait_for(lambda: len(probe.trajs) > n_before, 30, 'point trajectory (empty frame_id)')
    traj = trajectory_to_arrays(probe.trajs[-1], names)
    np.testing.assert_allclose(robot.end_point(traj.positions[-1]), goal, atol=1e-6)
    # one INFO line per accepted goal
    log = ros.wait_for(lambda: (lambda t: t if t.count('goal_point: planned') >= 2 else None)(
        proc.log()), 30, 'INFO lines of the planned goals')
    assert log.count('goal_point: planned') == 2, log


@pytest.mark.ros
def test_poly_nullspace_on_cable4_reports_the_tension_search_in_diagnostics(ros):
    robot = exo_description.load_robot('cable4')
    q_i = robot.inverse_kinematics([-0.4731, -0.1698, 0.2536])     # paper 002, Sec. V
    x_f = [-0.4321, -0.2044, 0.3156]
    ros.start('exo_planner', 'planner', params={
        'robot': 'cable4', 'method': 'poly_nullspace', 'duration_s': 2.0, 'rate_hz': 100,
        'poly.max_evaluations': 20, 'joint_state_timeout_s': 0.0})
    probe = Probe(ros, robot)
    probe.q = list(q_i)
    probe.wait_for_start()
    st = probe.send(probe.pub_point, array_to_point_stamped(x_f), Level.OK, 'goal_point')
    assert st.values['method'] == 'poly_nullspace'
    assert float(st.values['infeasible_samples']) == 0.0
    assert float(st.values['feasibility_margin']) >= 0.0
    ros.wait_for(lambda: probe.trajs, 30, 'poly trajectory')
    traj = trajectory_to_arrays(probe.trajs[-1], robot.joint_names)
    np.testing.assert_allclose(traj.positions[0], q_i, atol=1e-9)
    np.testing.assert_allclose(robot.end_point(traj.positions[-1]), x_f, atol=1e-6)
    np.testing.assert_allclose(traj.velocities[[0, -1]], 0.0, atol=1e-9)


def test_config_yaml_declares_exactly_the_node_parameters_with_the_same_defaults():
    import yaml
    from exo_planner.nodes.planner import PARAMETERS, config_dir
    params = yaml.safe_load((config_dir() / 'planner.yaml').read_text())['/**']['ros__parameters']
    assert set(params) == set(PARAMETERS)
    for name, (default, _) in PARAMETERS.items():
        assert params[name] == default, name


@pytest.mark.ros
def test_a_bad_dds_realtime_priority_stops_the_planner_with_a_clear_error(ros):
    proc = ros.start('exo_planner', 'planner', params={**PARAMS, 'dds_realtime_priority': 120})
    proc.expect_exit = True
    assert proc.proc.wait(60) == 2
    assert 'dds_realtime_priority=120 must be an integer in 0..99' in proc.log()
