"""The papers' scenarios, each run as separate node processes talking over DDS, then analysed.

A scenario starts the nodes exactly as `ros2 run` would (installed executables, parameters from
the YAML files in `exo_description/config/scenarios/` that the launch files use too), records
the run with `bag_record`, triggers the motion (a service call or a goal message), waits for the
plan to finish on the bridge's own clock, stops the recorder, and hands the bag to
`analysis.py`. Shortened variants (`short=True`) serve the end-to-end test.
"""
from __future__ import annotations

import math
import signal
import subprocess
import sys
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable, Optional

import numpy as np
import yaml

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / 'tests'))
from ros_harness import RosHarness  # noqa: E402

SCENARIO_DIR = ROOT / 'exo_description' / 'config' / 'scenarios'

NODE_PACKAGES = {
    'hardware_bridge': 'exo_hardware',
    'joint_controller': 'exo_controller',
    'cable_allocator': 'exo_controller',
    'planner': 'exo_planner',
}


@dataclass
class Scenario:
    """One run: which parameter file, which nodes, what triggers the motion, how long it lasts."""

    name: str
    group: str
    title: str
    params_file: str
    nodes: tuple
    trigger: str                       # 'plan_circle' | 'goal_point_planner' | 'goal_point_controller'
    motion_s: float                    # how long to record after the trigger (bridge time)
    goal_point: Optional[tuple] = None
    goal_joint: Optional[tuple] = None
    overrides: dict = field(default_factory=dict)   # node -> {param: value}
    record: tuple = ('joint_states', 'joint_command', 'joint_trajectory', 'planned_path',
                     'diagnostics')

    def params(self, node: str) -> dict:
        """The node's parameters: its section of the scenario file, then the overrides."""
        doc = yaml.safe_load((SCENARIO_DIR / self.params_file).read_text())
        return _merge(doc.get(node, {}).get('ros__parameters', {}), self.overrides.get(node, {}))


@dataclass
class RunResult:
    scenario: Scenario
    bag: Path
    log_dir: Path
    wall_s: float


def _merge(base: dict, extra: dict) -> dict:
    out = dict(base)
    for k, v in extra.items():
        out[k] = _merge(out[k], v) if isinstance(v, dict) and isinstance(out.get(k), dict) else v
    return out


def flatten_params(params: dict, prefix: str = '') -> dict:
    out = {}
    for k, v in params.items():
        key = f'{prefix}{k}'
        if isinstance(v, dict):
            out.update(flatten_params(v, key + '.'))
        else:
            out[key] = v
    return out


STRESS = ('cpu_hogs', 'stop_controller', 'stop_bridge')


class Stress:
    """A busy machine while a scenario moves: `cpu_hogs` runs two busy-looping processes at
    normal priority; `stop_controller` and `stop_bridge` stop the joint_controller or the
    hardware_bridge process for 100 ms every 0.5 s (SIGSTOP / SIGCONT), as a VM stall or a
    debugger would."""

    def __init__(self, kind: str, ros) -> None:
        if kind not in STRESS:
            raise ValueError(f'stress {kind!r} is not one of {STRESS}')
        self.kind, self.ros = kind, ros
        self.hogs: list = []
        self.stops = 0
        self._done = threading.Event()
        self._thread: Optional[threading.Thread] = None

    def start(self) -> None:
        if self.kind == 'cpu_hogs':
            self.hogs = [subprocess.Popen([sys.executable, '-c', 'while True: pass'])
                         for _ in range(2)]
        else:
            target = 'hardware_bridge' if self.kind == 'stop_bridge' else 'joint_controller'
            proc = next(p for p in self.ros.processes if p.name == target)
            self._thread = threading.Thread(target=self._stop_loop, args=(proc.proc,),
                                            daemon=True)
            self._thread.start()

    def _stop_loop(self, proc) -> None:
        while not self._done.wait(0.4):
            if proc.poll() is not None:
                return
            proc.send_signal(signal.SIGSTOP)
            self._done.wait(0.1)
            proc.send_signal(signal.SIGCONT)
            self.stops += 1

    def stop(self) -> None:
        self._done.set()
        if self._thread is not None:
            self._thread.join(5.0)
        for h in self.hogs:
            h.kill()
            h.wait(5.0)


def run(scenario: Scenario, out_dir: Path, progress: Callable[[str], None] = print,
        stress: Optional[str] = None) -> RunResult:
    """Start the scenario's processes, record the run, and return where the bag is.

    `stress` (one of STRESS) loads the machine from the enable to the end of the recording.
    """
    from sensor_msgs.msg import JointState
    from std_srvs.srv import Trigger
    from trajectory_msgs.msg import JointTrajectory

    from exo_msgs_py import qos, topics

    t0 = time.monotonic()
    log_dir = out_dir / 'logs' / scenario.name
    log_dir.mkdir(parents=True, exist_ok=True)
    bag = out_dir / 'bags' / scenario.name
    if bag.exists():
        import shutil
        shutil.rmtree(bag)
    bag.parent.mkdir(parents=True, exist_ok=True)
    ros = RosHarness(log_dir)
    load = Stress(stress, ros) if stress else None
    try:
        for node in scenario.nodes:
            ros.start(NODE_PACKAGES[node], node, params=flatten_params(scenario.params(node)),
                      ros_args=('-r', f'__node:={node}'), name=node)
        states = ros.subscribe(JointState, topics.JOINT_STATES, qos.STATE)
        plans = ros.subscribe(JointTrajectory, topics.JOINT_TRAJECTORY, qos.PLAN)
        ros.wait_for(lambda: states, 60.0, 'joint_states from the bridge')
        before = {t: ros.node.count_subscribers(t) for t in scenario.record}
        recorder = ros.start('exo_msgs_py', 'bag_record',
                             args=('-o', str(bag), *scenario.record), name='bag_record')
        ros.wait_for(lambda: all(ros.node.count_subscribers(t) > before[t] for t in scenario.record),
                     60.0, 'the recorder to subscribe to every recorded topic')
        # enable only once the bridge's command stream flows, or its watchdog trips at once
        command_topic = topics.CABLE_COMMAND if 'cable_allocator' in scenario.nodes \
            else topics.JOINT_COMMAND
        commands = ros.subscribe(JointState, command_topic, qos.COMMAND)
        ros.wait_for(lambda: len(commands) >= 20, 60.0, f'a steady {command_topic} stream')
        if load is not None:
            load.start()
        ok = ros.call_service(Trigger, 'hardware_bridge/enable', timeout_s=30.0)
        if not ok.success:
            raise RuntimeError(f'{scenario.name}: enable failed: {ok.message}')
        progress(f'  {scenario.name}: bridge enabled, triggering the motion')
        stamp = lambda m: m.header.stamp.sec + m.header.stamp.nanosec * 1e-9  # noqa: E731
        n_plans = len(plans)
        send = _trigger(ros, scenario)
        if scenario.trigger == 'goal_point_controller':
            q0 = np.asarray(states[-1].position)
            send()
            # the window runs from the motion's onset, however long the goal took to arrive
            ros.wait_for(lambda: np.max(np.abs(np.asarray(states[-1].position) - q0)) > 1e-3,
                         30.0, 'the arm to start moving towards the goal point')
            motion_s = scenario.motion_s
        else:
            _plan(ros, scenario, send, plans, n_plans)
            duration = plans[-1].points[-1].time_from_start
            motion_s = duration.sec + duration.nanosec * 1e-9 + scenario.motion_s
        t_start = stamp(states[-1])
        ros.wait_for(lambda: stamp(states[-1]) >= t_start + motion_s, motion_s * 4 + 60.0,
                     f'{motion_s:.1f} s of motion')
        recorder.stop(timeout_s=20.0)
        if recorder.returncode not in (0, None):
            raise RuntimeError(f'{scenario.name}: bag_record exited {recorder.returncode}:\n'
                               f'{recorder.log()[-2000:]}')
    except Exception:
        sys.stderr.write(ros.logs()[-6000:])
        raise
    finally:
        if load is not None:
            load.stop()
        ros.close()
    return RunResult(scenario, bag, log_dir, time.monotonic() - t0)


def _trigger(ros, scenario: Scenario) -> Callable[[], Optional[str]]:
    """A function that sends the scenario's goal once; it returns a planner refusal, if any."""
    from std_srvs.srv import Trigger

    from exo_msgs_py import qos, topics
    from exo_msgs_py.conversions import array_to_point_stamped, arrays_to_joint_state

    if scenario.trigger == 'plan_circle':
        def send():
            res = ros.call_service(Trigger, 'planner/plan_circle', timeout_s=120.0)
            return None if res.success else res.message
        return send
    if scenario.trigger in ('goal_point_planner', 'goal_point_controller'):
        msg = array_to_point_stamped(scenario.goal_point)
        topic, qos_profile = topics.GOAL_POINT, qos.GOAL
    elif scenario.trigger == 'goal_joint':
        from exo_description import load_robot
        names = load_robot(scenario.params('planner')['robot']).joint_names
        msg = arrays_to_joint_state(names, position=scenario.goal_joint)
        topic, qos_profile = topics.GOAL_JOINT, qos.GOAL
    else:
        raise ValueError(f'unknown trigger {scenario.trigger!r}')
    pub = ros.node.create_publisher(type(msg), topic, qos_profile)
    ros.wait_for(lambda: pub.get_subscription_count() >= 1, 30.0, f'a {topic} subscriber')

    def send():
        pub.publish(msg)
        return None
    return send


def _plan(ros, scenario: Scenario, send, plans: list, n_plans: int) -> None:
    """Send the goal until the planner has a start state and plans; fail on any other refusal.

    A matched subscription does not mean the planner has received a joint state yet, so a
    refusal for that reason is retried; every other refusal ends the scenario with its reason.
    """
    from diagnostic_msgs.msg import DiagnosticArray

    from exo_msgs_py import qos, topics
    diags: list = []
    sub = ros.node.create_subscription(DiagnosticArray, topics.DIAGNOSTICS, diags.append,
                                       qos.DIAGNOSTICS)
    # a refusal is a volatile diagnostics message: be matched to every publisher first
    ros.wait_for(lambda: sub.get_publisher_count() >= max(
        1, ros.node.count_publishers(topics.DIAGNOSTICS)), 30.0, 'diagnostics matched')
    deadline = time.monotonic() + 180.0
    while True:
        seen = len(diags)
        refusal = send()

        def outcome():
            if len(plans) > n_plans:
                return 'planned'
            for d in diags[seen:]:
                for st in d.status:
                    if st.name.startswith('planner') and st.level[0] >= 2:
                        return st.message
            return refusal
        result = ros.wait_for(outcome, 150.0, 'the planned joint_trajectory')
        if result == 'planned':
            return
        if 'no joint state' not in result or time.monotonic() > deadline:
            raise RuntimeError(f'{scenario.name}: the planner refused the goal: {result}')
        retry_at = time.monotonic() + 0.5
        ros.wait_for(lambda: time.monotonic() >= retry_at, 5.0, 'the retry pause')


# --- the scenarios ------------------------------------------------------------------------

DEG = math.pi / 180.0
X_D_001 = (0.4989, 0.0887, -0.3229)
Q_INF_001 = tuple(v * DEG for v in (-60.0, 100.0, -20.0, 45.0))
X_F_002 = (-0.4321, -0.2044, 0.3156)
SIM_NODES = ('hardware_bridge', 'joint_controller', 'planner')
CABLE_NODES = ('hardware_bridge', 'cable_allocator', 'joint_controller', 'planner')
CABLE_RECORD = ('joint_states', 'joint_command', 'cable_command', 'cable_states',
                'joint_trajectory', 'planned_path', 'diagnostics')


def scenarios(short: bool = False) -> list:
    """Every scenario of the demo; `short` shortens motions for the end-to-end test."""
    circle_s = 3.0 if short else 10.0
    circle = {'circle': {'duration_s': circle_s}}
    out = []
    for plane in ('xz', 'xy'):
        for pe in (True, False):
            if short and plane == 'xy':
                continue
            out.append(Scenario(
                name=f'paper000_{plane}_{"pe" if pe else "nope"}', group='paper000',
                title=f'ZD circle in {plane.upper()} {"with" if pe else "without"} the PE row',
                params_file='paper000_circle.yaml', nodes=SIM_NODES, trigger='plan_circle',
                motion_s=0.5,
                overrides={'planner': {'pe_constraint': pe,
                                       'circle': {'plane': plane, 'duration_s': circle_s}}}))
    out.append(Scenario(
        name='paper001_sndf', group='paper001', title='SNDF + computed torque (Eq. 50)',
        params_file='paper001_reach.yaml', nodes=SIM_NODES, trigger='goal_joint',
        goal_joint=Q_INF_001, motion_s=2.0,
        overrides={'joint_controller': {'law': 'computed_torque'}}))
    for mode, title in (('none', 'VSDH without the plane constraint (Eq. 51)'),
                        ('constraint', 'VSDH with the plane constraint (Eq. 19)')):
        if short and mode == 'none':
            continue
        out.append(Scenario(
            name=f'paper001_vsdh_{mode}', group='paper001', title=title,
            params_file='paper001_reach.yaml', nodes=('hardware_bridge', 'joint_controller'),
            trigger='goal_point_controller', goal_point=X_D_001, motion_s=3.0 if short else 5.0,
            overrides={'joint_controller': {'vsdh': {'lambda_mode': mode}}},
            record=('joint_states', 'joint_command', 'diagnostics')))
    for method in ('min_norm', 'safety'):
        if short and method == 'safety':
            continue
        out.append(Scenario(
            name=f'paper002_{method}', group='paper002',
            title=f'polynomial-nullspace + computed torque, tensions by {method}',
            params_file='paper002_cable.yaml', nodes=CABLE_NODES, trigger='goal_point_planner',
            goal_point=X_F_002, motion_s=1.0, record=CABLE_RECORD,
            overrides={'cable_allocator': {'method': method}}))
    for mode in ('PPM', 'CSP'):
        if short and mode == 'CSP':
            continue
        out.append(Scenario(
            name=f'can_{mode.lower()}', group='can',
            title=f'paper 000 circle over CAN, six emulated EPOS4 in {mode}',
            params_file='paper000_circle_can.yaml', nodes=SIM_NODES, trigger='plan_circle',
            motion_s=1.0,
            overrides={'hardware_bridge': {'can': {'mode': '' if mode == 'PPM' else mode}},
                       'joint_controller': ({} if mode == 'PPM' else {'stream_rate_hz': 100.0}),
                       'planner': circle}))
    return out
