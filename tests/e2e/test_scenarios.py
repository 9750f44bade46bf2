"""End to end: shortened versions of the demo's scenarios through real node processes.

Each scenario runs the installed executables over DDS (test-unique domain), is recorded by
bag_record, and is judged from its bag only, as `make demo` does.
"""
import signal
import sys
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT / 'demo'))

import analysis  # noqa: E402
import bands  # noqa: E402
import scenarios  # noqa: E402
from bagdata import load_run  # noqa: E402

pytestmark = [pytest.mark.e2e, pytest.mark.ros, pytest.mark.slow]
SHORT = {s.name: s for s in scenarios.scenarios(short=True)}


@pytest.fixture(scope='module')
def out_dir(tmp_path_factory):
    return tmp_path_factory.mktemp('e2e')


def _run(name, out_dir, stress=None):
    result = scenarios.run(SHORT[name], out_dir / (stress or 'quiet'), progress=lambda m: None,
                           stress=stress)
    run = load_run(result.bag)
    assert run.counts.get('joint_states', 0) > 100, run.counts
    return run


def _judged(name, run, figures):
    """The scenario's figures with the loop-health ones, asserted within the demo's bands."""
    robot = {'paper000': 'industrial6', 'can': 'industrial6', 'paper001': 'rehab4',
             'paper002': 'cable4'}[SHORT[name].group]
    values = dict(figures.values, **analysis.loop_health(run, robot))
    print(name, {k: v for k, v in values.items() if isinstance(v, (int, float))})
    assert not bands.failures(name, values), bands.failures(name, values)
    return values


# every closed loop of the demo under each stress: two busy processes; the controller stopped
# 100 ms every 0.5 s (the bridge's command deadline then lets the arm coast 100 ms and holds it
# until the controller is back); the bridge stopped as long (the sim runs the gap on the last
# command, as drives keep their set-point while their master stalls)
STRESSED = [(name, stress) for name in ('paper001_vsdh_constraint', 'paper000_xz_pe',
                                        'paper002_min_norm')
            for stress in scenarios.STRESS]
STRESS_IDS = [f'{name}-{stress}' for name, stress in STRESSED]


@pytest.mark.parametrize('name,stress', STRESSED, ids=STRESS_IDS)
def test_closed_loop_holds_its_bands_on_a_busy_machine(name, stress, out_dir):
    """Two busy processes, or the controller or the bridge stopped 100 ms every 0.5 s: the same
    bands."""
    run = _run(name, out_dir, stress)
    if name.startswith('paper000'):
        figures = analysis.tracking(run, 'industrial6')
    elif name.startswith('paper001'):
        figures = analysis.reach(run, 'rehab4', scenarios.X_D_001)
    else:
        figures = analysis.cables(run, 'cable4')
    _judged(name, run, figures)


def test_paper000_pe_row_flattens_potential_energy_and_arm_tracks(out_dir):
    run = _run('paper000_xz_pe', out_dir)
    pe = _judged('paper000_xz_pe', run, analysis.tracking(run, 'industrial6'))
    run = _run('paper000_xz_nope', out_dir)
    nope = _judged('paper000_xz_nope', run, analysis.tracking(run, 'industrial6'))
    print(f"PEVI plan without/with: {nope['pevi_plan_js']:.4f} / {pe['pevi_plan_js']:.3e} J s; "
          f"measured {nope['pevi_measured_js']:.4f} / {pe['pevi_measured_js']:.4f} J s; "
          f"tracking after 1 s {pe['tracking_error_after_1s_mm']:.3f} mm")
    assert pe['pevi_plan_js'] < 1e-3 * nope['pevi_plan_js']
    assert pe['pevi_measured_js'] < nope['pevi_measured_js']


def test_paper001_vsdh_reaches_the_target_and_keeps_the_plane(out_dir):
    run = _run('paper001_vsdh_constraint', out_dir)
    # the unit tests hold the plane to 1e-7 m on the model; through DDS, HTF, 200 Hz sampling and
    # the sim's friction a few mm remain (Eq. 51 leaves tens of mm): the band is 10 mm
    _judged('paper001_vsdh_constraint', run, analysis.reach(run, 'rehab4', scenarios.X_D_001))


def test_paper002_cable_arm_tracks_with_tensions_in_bounds_and_safety_lowers_shoulder_force(
        out_dir):
    run = _run('paper002_min_norm', out_dir)
    f = _judged('paper002_min_norm', run, analysis.cables(run, 'cable4'))
    print(f"joint tracking error max {f['joint_error_max_rad']:.4f} rad, end point "
          f"{f['tracking_error_max_mm']:.2f} mm; tensions {f['tension_min_n']:.1f}.."
          f"{f['tension_max_n']:.1f} N; shoulder-force index on this motion min_norm "
          f"{f['offline_shoulder_index_min_norm']:.3f}, safety {f['offline_shoulder_index_safety']:.3f}")
    assert run.counts.get('cable_command', 0) > 100
    # paper 002 Sec. V: Eq. 13's tensions lower the largest shoulder force by 10-50 %
    assert f['offline_shoulder_index_safety'] <= 0.9 * f['offline_shoulder_index_min_norm']


def test_can_ppm_circle_tracks_through_emulated_epos4(out_dir):
    run = _run('can_ppm', out_dir)
    _judged('can_ppm', run, analysis.tracking(run, 'industrial6'))


def test_bridge_holds_when_the_controller_dies(ros):
    """Kill the controller mid-run: the bridge's watchdog holds the arm and says so."""
    from diagnostic_msgs.msg import DiagnosticArray
    from sensor_msgs.msg import JointState
    from std_srvs.srv import Trigger

    from exo_msgs_py import qos, topics
    sc = SHORT['paper001_vsdh_constraint']
    for node in ('hardware_bridge', 'joint_controller'):
        params = scenarios.flatten_params(sc.params(node))
        params['command_timeout'] = 1.0  # a VM stall must not trip it before the kill
        ros.start(scenarios.NODE_PACKAGES[node], node, params=params, name=node)
    states = ros.subscribe(JointState, topics.JOINT_STATES, qos.STATE)
    diags = ros.subscribe(DiagnosticArray, topics.DIAGNOSTICS, qos.DIAGNOSTICS)
    ros.wait_for(lambda: states, 60.0, 'joint_states')
    ros.wait_for(lambda: ros.node.count_publishers(topics.JOINT_COMMAND) >= 1, 60.0,
                 'the controller to publish')
    assert ros.call_service(Trigger, 'hardware_bridge/enable').success
    from exo_msgs_py.conversions import array_to_point_stamped
    goal = ros.node.create_publisher(type(array_to_point_stamped([0, 0, 0])), topics.GOAL_POINT,
                                     qos.GOAL)
    ros.wait_for(lambda: goal.get_subscription_count() >= 1, 30.0, 'the controller on goal_point')
    goal.publish(array_to_point_stamped(scenarios.X_D_001))
    q0 = np.array(states[-1].position)
    ros.wait_for(lambda: np.abs(np.array(states[-1].position) - q0).max() > 0.05, 30.0,
                 'the arm to move toward the goal')
    controller = next(p for p in ros.processes if p.name == 'joint_controller')
    controller.expect_exit = True
    controller.send_signal(signal.SIGKILL)

    def watchdog_reported():
        return any(st.name == 'hardware_bridge: watchdog' and st.level[0] >= 1
                   for d in diags for st in d.status)
    ros.wait_for(watchdog_reported, 30.0, 'the bridge to report the command watchdog')
    # the quick stop brings the arm to rest, and then it stays there
    ros.wait_for(lambda: np.abs(states[-1].velocity).max() < 1e-3, 10.0,
                 'the quick stop to bring the arm to rest')
    held = len(states)
    ros.wait_for(lambda: len(states) >= held + 100, 30.0, '100 more joint states')
    q = np.array([m.position for m in states[held:]])
    assert np.ptp(q, axis=0).max() < 1e-3, 'the arm moved after the quick stop'
