"""exo_msgs_py.realtime: SCHED_FIFO on every thread plus mlockall, or a warning how to allow it.

Each case runs in a child process, so the test process itself never becomes real-time.
"""
from __future__ import annotations

import json
import os
import subprocess
import sys
import textwrap

import pytest

from exo_msgs_py import realtime

CHILD = textwrap.dedent('''
    import json, os, sys, threading, time
    from exo_msgs_py import realtime
    priority = int(sys.argv[1])
    drop = sys.argv[2] == 'drop'
    if drop:                          # an ordinary user without rtprio / memlock limits
        import resource
        resource.setrlimit(resource.RLIMIT_RTPRIO, (0, 0))
        resource.setrlimit(resource.RLIMIT_MEMLOCK, (65536, 65536))
        os.setgid(65534)
        os.setuid(65534)
    stop = threading.Event()
    early = [threading.Thread(target=stop.wait, daemon=True) for _ in range(3)]
    for t in early:
        t.start()
    text = realtime.apply(priority)
    late = threading.Thread(target=stop.wait, daemon=True)
    late.start()
    time.sleep(0.05)
    policies = {}
    for tid in os.listdir('/proc/self/task'):
        try:
            policies[tid] = [os.sched_getscheduler(int(tid)),
                             os.sched_getparam(int(tid)).sched_priority]
        except OSError:
            pass
    locked = [l for l in open('/proc/self/status') if l.startswith('VmLck')][0].split()[1]
    stop.set()
    print(json.dumps({'text': text, 'policies': policies, 'locked_kb': int(locked),
                      'fifo': os.SCHED_FIFO, 'native_late': late.native_id}))
''')


def run_child(priority: int, mode: str = 'keep') -> dict:
    out = subprocess.run([sys.executable, '-c', CHILD, str(priority), mode], capture_output=True,
                         text=True, timeout=60, env=dict(os.environ))
    assert out.returncode == 0, out.stderr
    return json.loads(out.stdout.strip().splitlines()[-1])


def can_set_fifo() -> bool:
    import resource
    return hasattr(os, 'SCHED_FIFO') and (
        os.geteuid() == 0 or resource.getrlimit(resource.RLIMIT_RTPRIO)[0] >= 50)


def test_zero_is_off_and_bad_priorities_raise():
    assert realtime.apply(0) == 'realtime off'
    for bad in (-1, 100, 1.5, True, '50'):
        with pytest.raises(ValueError, match='priority'):
            realtime.apply(bad)


@pytest.mark.skipif(not can_set_fifo(), reason='needs root or an rtprio limit')
def test_every_thread_gets_sched_fifo_and_later_threads_inherit_it():
    r = run_child(50)
    assert r['text'].startswith('SCHED_FIFO 50 on ') and 'memory locked' in r['text'], r['text']
    assert len(r['policies']) >= 5                     # main + 3 early + 1 late
    assert all(p == [r['fifo'], 50] for p in r['policies'].values()), r['policies']
    assert str(r['native_late']) in r['policies']
    assert r['locked_kb'] > 0


@pytest.mark.skipif(os.geteuid() != 0, reason='dropping to an unprivileged user needs root')
def test_not_permitted_returns_a_warning_saying_how_to_allow_it():
    r = run_child(50, 'drop')
    text = r['text']
    assert text.startswith('WARNING: SCHED_FIFO 50 not set'), text
    assert 'limits.conf' in text and 'rtprio' in text and 'memlock' in text and \
        'PREEMPT_RT' in text
    assert all(p[0] != r['fifo'] for p in r['policies'].values())


def test_without_memory_locking_only_the_scheduler_is_touched():
    if not can_set_fifo():
        pytest.skip('needs root or an rtprio limit')
    code = ('from exo_msgs_py import realtime; print(realtime.apply(10, lock_memory=False)); '
            'print([l for l in open("/proc/self/status") if l.startswith("VmLck")][0].split()[1])')
    out = subprocess.run([sys.executable, '-c', code], capture_output=True, text=True,
                         timeout=60)
    text, locked = out.stdout.strip().splitlines()
    assert text.startswith('SCHED_FIFO 10 on ') and 'memory' not in text
    assert locked == '0'


@pytest.mark.ros
def test_named_threads_only_the_dds_ones_of_a_ros_process(ros):
    """`threads=DDS_THREADS`: Fast DDS's socket, event and async threads get SCHED_FIFO; the
    Python threads and every other thread keep normal scheduling (bag_record, planner)."""
    if not can_set_fifo():
        pytest.skip('needs root or an rtprio limit')
    code = textwrap.dedent('''
        import json, os
        import rclpy
        from exo_msgs_py import realtime
        from exo_msgs_py.node import init
        init()
        node = rclpy.create_node('realtime_threads_test')
        text = realtime.apply(20, lock_memory=False, threads=realtime.DDS_THREADS)
        rows = []
        for tid in os.listdir('/proc/self/task'):
            try:
                name = open(f'/proc/self/task/{tid}/comm').read().strip()
                rows.append([name, os.sched_getscheduler(int(tid)),
                             os.sched_getparam(int(tid)).sched_priority])
            except OSError:
                pass
        print(json.dumps({'text': text, 'rows': rows, 'fifo': os.SCHED_FIFO}))
        node.destroy_node()
        rclpy.shutdown()
    ''')
    out = subprocess.run([sys.executable, '-c', code], capture_output=True, text=True,
                         timeout=60, env=ros.env)      # the test's own ROS_DOMAIN_ID
    assert out.returncode == 0, out.stderr
    r = json.loads(out.stdout.strip().splitlines()[-1])
    dds = [row for row in r['rows'] if row[0].startswith(realtime.DDS_THREADS)]
    other = [row for row in r['rows'] if not row[0].startswith(realtime.DDS_THREADS)]
    assert any(name.startswith('dds.udp') for name, _, _ in dds), r['rows']
    assert all(policy == r['fifo'] and prio == 20 for _, policy, prio in dds), r['rows']
    assert other and all(policy != r['fifo'] for _, policy, _ in other), r['rows']
    assert r['text'] == f'SCHED_FIFO 20 on {len(dds)} threads (dds.udp*, dds.shm*, dds.ev*, ' \
                        'dds.rx*, dds.asyn*)', r['text']
