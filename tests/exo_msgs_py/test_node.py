"""The node skeleton's shutdown: a second stop signal during teardown does not kill the
process half-way (ros2 launch signals every process again as each required one exits)."""
import subprocess
import sys
import textwrap


def test_after_ignore_stop_signals_a_second_sigint_lets_the_teardown_finish():
    script = textwrap.dedent('''
        import os, signal, sys, time
        from exo_msgs_py.node import ignore_stop_signals
        ignore_stop_signals()
        os.kill(os.getpid(), signal.SIGINT)
        os.kill(os.getpid(), signal.SIGTERM)
        time.sleep(0.1)
        print('teardown finished', flush=True)
    ''')
    out = subprocess.run([sys.executable, '-c', script], capture_output=True, text=True,
                         timeout=60)
    assert out.returncode == 0, out.stderr
    assert 'teardown finished' in out.stdout


def test_the_suite_nodes_ignore_stop_signals_in_their_teardown():
    from pathlib import Path
    root = Path(__file__).resolve().parents[2]
    node_py = (root / 'exo_msgs_py' / 'exo_msgs_py' / 'node.py').read_text()
    bridge = (root / 'exo_hardware' / 'exo_hardware' / 'nodes' / 'hardware_bridge.py').read_text()
    for source in (node_py, bridge):
        teardown = source[source.rindex('    finally:'):]
        assert teardown.splitlines()[1].strip() == 'ignore_stop_signals()'
