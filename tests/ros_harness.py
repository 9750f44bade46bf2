"""Start installed node executables as real processes and talk to them over DDS.

Every process (and the test's own rclpy context) runs with ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST
and a ROS_DOMAIN_ID unique to the test, so discovery never leaves the machine and concurrent
test runs do not hear each other. Waiting is always polling for a condition with a deadline.
"""
from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path
from typing import Any, Callable, Optional

import yaml

from exo_msgs_py.dds import configure_environment

VENV = Path(sys.executable).parent.parent


def find_executable(package: str, executable: str) -> Path:
    """Where `ros2 run package executable` would find it: <prefix>/lib/<package>/<executable>.

    Looks in this venv (pip install -e puts console scripts there, see setup.cfg) and then in
    the prefixes of AMENT_PREFIX_PATH (a colcon install).
    """
    prefixes = [VENV] + [Path(p) for p in os.environ.get('AMENT_PREFIX_PATH', '').split(os.pathsep) if p]
    for prefix in prefixes:
        exe = prefix / 'lib' / package / executable
        if exe.is_file() and os.access(exe, os.X_OK):
            return exe
    raise FileNotFoundError(f'{package}/{executable} is not installed under any of {prefixes}')
_used_domains: set = set()


def pick_domain_id() -> int:
    """A domain id in 1..200 that no other test of this run used, spread by process id."""
    start = (os.getpid() * 37 + int(time.time() * 1000)) % 200
    for k in range(200):
        d = 1 + (start + k * 7) % 200
        if d not in _used_domains:
            _used_domains.add(d)
            return d
    raise RuntimeError('no free ROS_DOMAIN_ID left in 1..200')


def ros_env(domain_id: int) -> dict:
    """The environment every ROS process of a test runs with."""
    env = dict(os.environ)
    env['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
    env['ROS_DOMAIN_ID'] = str(domain_id)
    env.setdefault('RMW_IMPLEMENTATION', 'rmw_fastrtps_cpp')
    configure_environment(env)     # the suite's UDP user-data profile, as every node sets it
    env['PYTHONUNBUFFERED'] = '1'
    env['RCUTILS_COLORIZED_OUTPUT'] = '0'
    return env


class NodeProcess:
    """One started executable, with its log file."""

    def __init__(self, name: str, argv: list, env: dict, log_path: Path) -> None:
        self.name = name
        self.argv = argv
        self.log_path = log_path
        self._log = open(log_path, 'wb')
        self.proc = subprocess.Popen(argv, env=env, stdout=self._log, stderr=subprocess.STDOUT,
                                     stdin=subprocess.DEVNULL, start_new_session=True)

    @property
    def returncode(self) -> Optional[int]:
        return self.proc.poll()

    def log(self) -> str:
        if not self._log.closed:
            self._log.flush()
        return self.log_path.read_text(errors='replace')

    def send_signal(self, sig: int) -> None:
        if self.proc.poll() is None:
            self.proc.send_signal(sig)

    def stop(self, timeout_s: float = 10.0) -> Optional[int]:
        """SIGINT, then SIGKILL (whole process group) after `timeout_s`; returns the exit code."""
        if self.proc.poll() is None:
            self.proc.send_signal(signal.SIGINT)
            try:
                self.proc.wait(timeout_s)
            except subprocess.TimeoutExpired:
                try:
                    os.killpg(self.proc.pid, signal.SIGKILL)
                except ProcessLookupError:
                    pass
                self.proc.wait(5.0)
        self._log.close()
        return self.proc.returncode


class RosHarness:
    """Per-test ROS context: a domain id, started processes, and a test-side node."""

    def __init__(self, log_dir: Path) -> None:
        self.domain_id = pick_domain_id()
        self.env = ros_env(self.domain_id)
        self.log_dir = log_dir
        self.processes: list = []
        self._context = None
        self._node = None
        self._executor = None

    # -- processes ---------------------------------------------------------------------------
    def start(self, package: str, executable: str, params: Optional[dict] = None,
              args: tuple = (), ros_args: tuple = (), name: Optional[str] = None) -> NodeProcess:
        """Start an installed executable as `ros2 run package executable` would, with parameters.

        `params` go through a parameter file (`/**: ros__parameters:`), so lists and nested
        names (`can.interface`) work as in a user's YAML.
        """
        exe = find_executable(package, executable)
        name = name or f'{executable}_{len(self.processes)}'
        argv = [str(exe), *args]
        extra = list(ros_args)
        if params:
            pfile = self.log_dir / f'{name}_params.yaml'
            pfile.write_text(yaml.safe_dump({'/**': {'ros__parameters': params}}))
            extra += ['--params-file', str(pfile)]
        if extra:
            argv += ['--ros-args', *extra]
        return self.start_argv(name, argv)

    def start_argv(self, name: str, argv: list, env: Optional[dict] = None) -> NodeProcess:
        """Start any command line in this test's ROS environment (e.g. a colcon-installed file);
        `env` entries override that environment for this process only."""
        p = NodeProcess(name, [str(a) for a in argv], {**self.env, **(env or {})},
                        self.log_dir / f'{name}.log')
        self.processes.append(p)
        return p

    # -- the test's own node -----------------------------------------------------------------
    @property
    def node(self):
        """A test-side rclpy node in this test's domain (created on first use)."""
        if self._node is None:
            import rclpy
            from rclpy.executors import SingleThreadedExecutor
            os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
            configure_environment()
            self._context = rclpy.Context()
            rclpy.init(context=self._context, domain_id=self.domain_id)
            self._node = rclpy.create_node(f'test_probe_{os.getpid()}', context=self._context)
            self._executor = SingleThreadedExecutor(context=self._context)
            self._executor.add_node(self._node)
        return self._node

    def spin_once(self, timeout_s: float = 0.05) -> None:
        self.node
        self._executor.spin_once(timeout_sec=timeout_s)

    def wait_for(self, condition: Callable[[], Any], timeout_s: float = 30.0,
                 what: str = 'condition') -> Any:
        """Spin the test node until `condition()` is truthy; fail with `what` after the deadline.

        Also fails early when a started process died.
        """
        deadline = time.monotonic() + timeout_s
        while True:
            value = condition()
            if value:
                return value
            for p in self.processes:
                if p.returncode is not None and p.returncode != 0 and not getattr(p, 'expect_exit', False):
                    raise AssertionError(f'{p.name} exited with {p.returncode} while waiting '
                                         f'for {what}:\n{p.log()[-4000:]}')
            if time.monotonic() > deadline:
                raise AssertionError(f'timed out after {timeout_s} s waiting for {what}')
            self.spin_once(0.02)

    def subscribe(self, msg_type, topic: str, qos) -> list:
        """Subscribe and return the list that received messages are appended to."""
        received: list = []
        self.node.create_subscription(msg_type, topic, received.append, qos)
        return received

    def wait_for_message(self, msg_type, topic: str, qos, timeout_s: float = 30.0,
                         predicate: Callable[[Any], bool] = lambda m: True):
        """First message on `topic` that satisfies `predicate`."""
        received = self.subscribe(msg_type, topic, qos)
        return self.wait_for(lambda: next((m for m in received if predicate(m)), None),
                             timeout_s, f'a message on {topic}')

    def call_service(self, srv_type, name: str, request=None, timeout_s: float = 30.0):
        """Call a service once it is available; return the response."""
        client = self.node.create_client(srv_type, name)
        self.wait_for(lambda: client.service_is_ready(), timeout_s, f'service {name}')
        future = client.call_async(request if request is not None else srv_type.Request())
        return self.wait_for(lambda: future.result() if future.done() else None, timeout_s,
                             f'response of {name}')

    def lifecycle_state(self, node_name: str) -> str:
        """The lifecycle state label of a managed node (`/NAME/get_state`)."""
        from lifecycle_msgs.srv import GetState
        return self.call_service(GetState, f'/{node_name}/get_state').current_state.label

    def lifecycle_change(self, node_name: str, transition_id: int) -> bool:
        """Ask a managed node for a transition (`/NAME/change_state`); True if it was taken."""
        from lifecycle_msgs.srv import ChangeState
        req = ChangeState.Request()
        req.transition.id = transition_id
        return self.call_service(ChangeState, f'/{node_name}/change_state', req).success

    def assert_quiet_after_now(self, stream: list, what: str, quiet_s: float = 0.5) -> None:
        """No message of `stream` is stamped later than now, over the next `quiet_s` of the
        harness clock (messages already on their way may still arrive: the stamps tell them
        apart)."""
        clock = self.node.get_clock()
        t0 = clock.now().nanoseconds
        self.wait_for(lambda: clock.now().nanoseconds - t0 > quiet_s * 1e9, 30.0,
                      f'{quiet_s:g} s to pass')
        late = [m for m in list(stream)
                if m.header.stamp.sec * 1_000_000_000 + m.header.stamp.nanosec > t0]
        assert not late, f'{what}: {len(late)} stamped after it'

    def close(self) -> None:
        for p in self.processes:
            p.stop()
        if self._node is not None:
            import rclpy
            self._executor.shutdown()
            self._node.destroy_node()
            rclpy.try_shutdown(context=self._context)
            self._node = None

    def logs(self) -> str:
        return '\n'.join(f'===== {p.name} ({" ".join(map(str, p.argv))}) exit={p.returncode}\n'
                         f'{p.log()[-8000:]}' for p in self.processes)
