"""Bags: recording throughput at 3000 msg/s, and offline replay through a controller.

1. Recording. One publisher process sends sensor_msgs/JointState on three topics at 1000 Hz
   each (3000 msg/s, sequence number in header.frame_id) for `--seconds` (default 60).
   `bag_record` (mcap, and with `--storage sqlite3` that storage) and, as the baseline in the
   same run on the same stream, a bare raw subscriber that only counts, run side by side.
   Prints messages/s, drops (sent - recorded, by sequence), CPU of each process during the
   stream [% of one core] and the ratio recorder / bare subscriber, and the receive latency
   (bag timestamp - publish stamp) median / p99.
2. Replay. A synthetic 20 s bag (rehab4 joint_states at 500 Hz plus one joint_trajectory) is
   replayed through the suite's joint controller (`exo_controller.JointControlLoop`,
   pd_gravity and computed_torque at 200 Hz; and cable4 pd_gravity with the min_norm
   tension allocator on a cable4 bag, and on a 5 s cable4 bag of the same motion whose
   demands mostly saturate the cables) and, as the baseline, through a null controller
   (zero effort: the bag reading, decoding and writing alone). Prints bag seconds per wall
   second (x real time), the share of the time the controller takes and, with an allocator,
   the share and mean call time of `TensionAllocator.allocate` within it.

Usage: python benchmarks/bench_bags.py [--seconds 60] [--storage mcap|sqlite3|both] [--replay-only]
"""
from __future__ import annotations

import argparse
import os
import shutil
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

VENV_LIB = Path(sys.executable).parent.parent / 'lib' / 'exo_msgs_py'
TOPICS = ('bench_a', 'bench_b', 'bench_c')
CLK_TCK = os.sysconf('SC_CLK_TCK')


# --- helper processes ---------------------------------------------------------------------

def _publisher(rate_hz: float, seconds: float, subscribers: int) -> None:
    import rclpy
    from rclpy.signals import SignalHandlerOptions
    from sensor_msgs.msg import JointState

    from exo_msgs_py import qos
    from exo_msgs_py.node import init as ros_init
    ros_init(signal_handler_options=SignalHandlerOptions.NO)
    node = rclpy.create_node('bench_bag_publisher')
    pubs = [node.create_publisher(JointState, t, qos.STATE) for t in TOPICS]
    deadline = time.monotonic() + 60.0
    while any(p.get_subscription_count() < subscribers for p in pubs):
        if time.monotonic() > deadline:
            print('NO SUBSCRIBERS', flush=True)
            return
        time.sleep(0.01)
    time.sleep(0.5)
    print('READY', flush=True)
    msg = JointState(name=['j1', 'j2', 'j3', 'j4'], position=[0.1, 0.2, 0.3, 0.4],
                     velocity=[0.0] * 4, effort=[0.0] * 4)
    period = 1.0 / rate_hz
    t0 = time.monotonic()
    k = 0
    while True:
        now = time.monotonic()
        if now - t0 >= seconds:
            break
        target = t0 + k * period
        if now < target:
            time.sleep(target - now)
            continue
        stamp = time.time_ns()
        msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(stamp, 1_000_000_000)
        msg.header.frame_id = str(k)
        for p in pubs:
            p.publish(msg)
        k += 1
    for p in pubs:
        p.wait_for_all_acked(rclpy.duration.Duration(seconds=5.0))
    print(f'SENT {k}', flush=True)
    node.destroy_node()
    rclpy.try_shutdown()


def _counter() -> None:
    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.signals import SignalHandlerOptions
    from sensor_msgs.msg import JointState

    from exo_msgs_py.bag.qos import DEFAULT_DEPTH
    from rclpy.qos import QoSProfile, ReliabilityPolicy

    from exo_msgs_py.node import init as ros_init
    stop = []
    signal.signal(signal.SIGINT, lambda *_: stop.append(1))
    ros_init(signal_handler_options=SignalHandlerOptions.NO)
    node = rclpy.create_node('bench_bag_counter')
    count = [0]

    def on_message(data: bytes, info: dict) -> None:
        count[0] += 1

    qos = QoSProfile(depth=DEFAULT_DEPTH, reliability=ReliabilityPolicy.RELIABLE)
    subs = [node.create_subscription(JointState, t, on_message, qos, raw=True) for t in TOPICS]
    ex = SingleThreadedExecutor()
    ex.add_node(node)
    while not stop:
        ex.spin_once(timeout_sec=0.05)
    before = -1
    while count[0] != before:
        before = count[0]
        ex.spin_once(timeout_sec=0.05)
    print(f'COUNT {count[0]}', flush=True)
    del subs
    node.destroy_node()
    rclpy.try_shutdown()


# --- recording benchmark -------------------------------------------------------------------

def _cpu_s(pid: int) -> float:
    fields = Path(f'/proc/{pid}/stat').read_text().rsplit(')', 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / CLK_TCK


def _wait_line(log: Path, prefix: str, timeout_s: float, proc: subprocess.Popen) -> str:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        for line in log.read_text(errors='replace').splitlines():
            if line.startswith(prefix):
                return line
        if proc.poll() is not None and prefix not in log.read_text(errors='replace'):
            break
        time.sleep(0.02)
    raise RuntimeError(f'no {prefix!r} in {log}:\n{log.read_text(errors="replace")[-3000:]}')


def bench_record(storage: str, seconds: float, tmp: Path) -> None:
    from rosbags.rosbag2 import Reader

    from exo_msgs_py.bag.types import typestore
    env = dict(os.environ, ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST', PYTHONUNBUFFERED='1')
    env.setdefault('ROS_DOMAIN_ID', str(201 + os.getpid() % 30))
    bag = tmp / f'record_{storage}'
    logs = {n: tmp / f'{n}_{storage}.log' for n in ('recorder', 'counter', 'publisher')}

    def spawn(name, argv):
        return subprocess.Popen(argv, env=env, stdout=open(logs[name], 'wb'),
                                stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL)
    rec = spawn('recorder', [str(VENV_LIB / 'bag_record'), *TOPICS, '-o', str(bag), '-s',
                             storage])
    cnt = spawn('counter', [sys.executable, __file__, '--role', 'counter'])
    pub = spawn('publisher', [sys.executable, __file__, '--role', 'publisher', '--seconds',
                              str(seconds)])
    try:
        _wait_line(logs['publisher'], 'READY', 90.0, pub)
        cpu0 = {'recorder': _cpu_s(rec.pid), 'counter': _cpu_s(cnt.pid)}
        t0 = time.monotonic()
        sent = int(_wait_line(logs['publisher'], 'SENT', seconds + 60.0, pub).split()[1])
        wall = time.monotonic() - t0
        cpu = {n: _cpu_s(p.pid) - cpu0[n] for n, p in (('recorder', rec), ('counter', cnt))}
    finally:
        for p in (rec, cnt):
            if p.poll() is None:
                p.send_signal(signal.SIGINT)
        for p in (rec, cnt, pub):
            try:
                p.wait(60.0)
            except subprocess.TimeoutExpired:
                p.kill()
    counted = int(_wait_line(logs['counter'], 'COUNT', 5.0, cnt).split()[1])
    store = typestore()
    seqs = {f'/{t}': [] for t in TOPICS}
    latency = []
    with Reader(bag) as reader:
        span_s = (reader.end_time - reader.start_time) * 1e-9
        for conn, ts, data in reader.messages():
            msg = store.deserialize_cdr(data, conn.msgtype)
            seqs[conn.topic].append(int(msg.header.frame_id))
            latency.append(ts - (msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec))
    total_sent = sent * len(TOPICS)
    recorded = sum(len(v) for v in seqs.values())
    drops = sum(len(set(range(sent)) - set(v)) for v in seqs.values())
    lat = np.asarray(latency) * 1e-6
    print(f'record [{storage}]: {total_sent} messages sent ({len(TOPICS)} topics x {sent}), '
          f'recorded {recorded} over {span_s:.1f} s of receive time '
          f'({recorded / span_s:.0f} msg/s), drops {drops}, '
          f'bag {sum(f.stat().st_size for f in bag.iterdir()) / 2**20:.1f} MiB')
    print(f'record [{storage}]: CPU recorder {100 * cpu["recorder"] / wall:.1f} % of a core, '
          f'bare counting subscriber (baseline) {100 * cpu["counter"] / wall:.1f} % '
          f'(counted {counted}, drops {total_sent - counted}); ratio '
          f'{cpu["recorder"] / max(cpu["counter"], 1e-9):.2f}')
    print(f'record [{storage}]: receive latency (bag time - publish stamp) median '
          f'{np.median(lat):.3f} ms, p99 {np.percentile(lat, 99):.3f} ms')


# --- replay benchmark -----------------------------------------------------------------------

class _NullController:
    def __init__(self, names) -> None:
        self.joint_names = tuple(names)
        self._ok = False

    def on_joint_state(self, state, t_s):
        self._ok = True

    def on_trajectory(self, trajectory, start_s, t_s):
        pass

    def on_goal_point(self, point, t_s):
        pass

    def on_rejected(self, what, reason, t_s):
        pass

    def step(self, t_s):
        from exo_controller.replay import ControllerOutput
        if not self._ok:
            return None
        return ControllerOutput(self.joint_names, effort=np.zeros(len(self.joint_names)))


def _replay_input(path: Path, seconds: float, robot_name: str = 'rehab4') -> tuple:
    from exo_description import load_robot

    from exo_msgs_py.bag import BagWriter
    from exo_msgs_py.bag.types import joint_state_cdr, typestore
    robot = load_robot(robot_name)
    names = tuple(robot.joint_names)
    T = typestore().types
    t0 = 1_700_000_000_000_000_000
    q_home = np.zeros(robot.nq)
    q_goal = q_home + 0.3
    with BagWriter(path, 'mcap', flush_interval_s=np.inf, flush_bytes=2**62) as w:
        js = w.add_topic('/joint_states', 'sensor_msgs/msg/JointState')
        jt = w.add_topic('/joint_trajectory', 'trajectory_msgs/msg/JointTrajectory')
        traj_ns = t0 + 100_000_000
        pts = [T['trajectory_msgs/msg/JointTrajectoryPoint'](
            positions=q_home + (q_goal - q_home) * s, velocities=np.empty(0),
            accelerations=np.empty(0), effort=np.empty(0),
            time_from_start=T['builtin_interfaces/msg/Duration'](sec=int(s * 10), nanosec=0))
            for s in (0.0, 0.5, 1.0)]
        sec, nsec = divmod(traj_ns, 1_000_000_000)
        traj = T['trajectory_msgs/msg/JointTrajectory'](
            header=T['std_msgs/msg/Header'](stamp=T['builtin_interfaces/msg/Time'](
                sec=sec, nanosec=nsec), frame_id=''), joint_names=list(names), points=pts)
        for k in range(int(seconds * 500)):
            ts = t0 + k * 2_000_000
            if k == 50:
                w.write(jt, traj_ns, bytes(typestore().serialize_cdr(
                    traj, 'trajectory_msgs/msg/JointTrajectory')))
            s = min(1.0, k / (seconds * 500))
            q = q_home + (q_goal - q_home) * s + 0.002 * np.sin(np.arange(robot.nq) + k / 50)
            w.write(js, ts, joint_state_cdr(names, q, np.full(robot.nq, 0.01), stamp_ns=ts))
    return names


REPLAY_TARGET_X = 10.0    # bag seconds per wall second (issue 15)


def bench_replay(tmp: Path, seconds: float = 20.0) -> None:
    from exo_controller.replay import controller_from_config, replay_bag
    bag = tmp / 'replay_in'
    names = _replay_input(bag, seconds)
    base = replay_bag(bag, tmp / 'replay_null', _NullController(names), rate_hz=200.0)
    print(f'replay [null controller, baseline]: {base.bag_duration_s:.1f} s of bag in '
          f'{base.wall_s:.3f} s = {base.realtime_factor:.1f}x real time '
          f'({base.steps} steps, {sum(base.inputs.values())} inputs)')
    cable_bag = tmp / 'replay_in_cable4'
    _replay_input(cable_bag, seconds, 'cable4')
    # the same motion in a quarter of the time: about 65 % of its ticks demand more than the
    # cables can make, so the allocator's saturation path (max_scale, scaled re-solve) runs
    fast_bag = tmp / 'replay_in_cable4_fast'
    _replay_input(fast_bag, seconds / 4, 'cable4')
    cases = [('rehab4', law, None, bag, '') for law in ('pd_gravity', 'computed_torque')]
    cases.append(('cable4', 'pd_gravity', {'method': 'min_norm'}, cable_bag, ''))
    cases.append(('cable4', 'pd_gravity', {'method': 'min_norm'}, fast_bag, ', fast motion'))
    for robot, law, allocator, in_bag, note in cases:
        config = {'robot': robot, 'controller': {'law': law, 'rate_hz': 200.0}}
        if allocator:
            config['allocator'] = allocator
        ctrl, rate = controller_from_config(config)
        allocate_s = _time_allocator(ctrl)
        res = replay_bag(in_bag, tmp / f'replay_{in_bag.name}_{law}', ctrl, rate_hz=rate)
        # the baseline scaled to this bag's length (same message and tick rates)
        base_s = base.wall_s * res.bag_duration_s / base.bag_duration_s
        share = max(0.0, 1.0 - base_s / res.wall_s)
        what = (f'{robot} {law}' + (f' + {allocator["method"]} allocator' if allocator else '')
                + note)
        verdict = 'PASS' if res.realtime_factor >= REPLAY_TARGET_X else 'FAIL'
        split = ''
        if allocate_s:
            split = (f' (allocator {100 * allocate_s[0] / res.wall_s:.0f} %, '
                     f'{1e6 * allocate_s[0] / max(allocate_s[1], 1):.0f} us a call)')
        print(f'replay [{what} @ {rate:.0f} Hz]: {res.bag_duration_s:.1f} s of bag in '
              f'{res.wall_s:.3f} s = {res.realtime_factor:.1f}x real time '
              f'(target >= {REPLAY_TARGET_X:.0f}x {verdict}); ratio to baseline '
              f'{res.wall_s / base_s:.2f}, controller share {100 * share:.0f} %{split}')


def _time_allocator(ctrl) -> list:
    """[seconds, calls] spent in the adapter's allocator during the replay ([] without one)."""
    allocator = getattr(ctrl, 'allocator', None)
    if allocator is None:
        return []
    spent = [0.0, 0]
    real = allocator.allocate

    def timed(*args, **kwargs):
        start = time.perf_counter()
        try:
            return real(*args, **kwargs)
        finally:
            spent[0] += time.perf_counter() - start
            spent[1] += 1
    allocator.allocate = timed
    return spent


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__)
    p.add_argument('--seconds', type=float, default=60.0, help='recording stream length [s]')
    p.add_argument('--storage', choices=('mcap', 'sqlite3', 'both'), default='mcap')
    p.add_argument('--role', choices=('bench', 'publisher', 'counter'), default='bench')
    p.add_argument('--replay-only', action='store_true', help='skip the recording benchmark')
    opts, _ = p.parse_known_args()
    if opts.role == 'publisher':
        return _publisher(1000.0, opts.seconds, subscribers=2)
    if opts.role == 'counter':
        return _counter()
    tmp = Path(tempfile.mkdtemp(prefix='bench_bags_'))
    try:
        bench_replay(tmp)
        storages = ('mcap', 'sqlite3') if opts.storage == 'both' else (opts.storage,)
        for storage in () if opts.replay_only else storages:
            bench_record(storage, opts.seconds, tmp)
    finally:
        shutil.rmtree(tmp, ignore_errors=True)


if __name__ == '__main__':
    main()
