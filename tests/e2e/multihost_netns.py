"""Two hosts on one machine: a pair of network namespaces joined by a veth pair (test helper).

`HostPair.create()` makes namespaces `<prefix>a` and `<prefix>b` with 10.231.0.1/24 and
10.231.0.2/24 on the veth ends, loopback up and a multicast route on the veth, so DDS
discovery (multicast 239.255.0.1) and user data never leave the pair; the addresses exist
only inside these namespaces. `HostPair.destroy()` removes both and is safe to call on a
half-made pair. Needs root and iproute2's `ip netns`; `unavailable()` says why not.
"""
from __future__ import annotations

import os
import secrets
import shutil
import subprocess
from dataclasses import dataclass
from typing import List, Optional, Sequence

SUBNET = '10.231.0'


@dataclass(frozen=True)
class Host:
    """One namespace of the pair: its name, veth device and address."""

    netns: str
    device: str
    address: str

    def argv(self, command: Sequence[object]) -> List[str]:
        """`command` run inside this namespace; `ip netns exec` execs it (same pid, signals)."""
        return ['ip', 'netns', 'exec', self.netns, *map(str, command)]


def _ip(*args: str) -> None:
    res = subprocess.run(['ip', *args], capture_output=True, text=True, timeout=30)
    if res.returncode != 0:
        raise RuntimeError(f'ip {" ".join(args)} failed ({res.returncode}): '
                           f'{(res.stderr or res.stdout).strip()}')


def unavailable() -> Optional[str]:
    """Why two namespaces cannot be made here (not root, no `ip`, no `ip netns`), else None."""
    if os.geteuid() != 0:
        return 'creating network namespaces needs root'
    if shutil.which('ip') is None:
        return "iproute2's `ip` is not installed"
    res = subprocess.run(['ip', 'netns', 'list'], capture_output=True, text=True, timeout=30)
    if res.returncode != 0:
        return f'`ip netns` is unavailable: {(res.stderr or res.stdout).strip()}'
    return None


class HostPair:
    """The exoskeleton's computer (`exo`, .1) and the workstation (`ws`, .2)."""

    def __init__(self, prefix: Optional[str] = None) -> None:
        # interface names hold 15 characters: 'exo' + 5 digits + 4 hex + 'a'/'b'
        self.prefix = prefix or f'exo{os.getpid() % 100000:05d}{secrets.token_hex(2)}'
        self.exo = Host(self.prefix + 'a', self.prefix + 'a', f'{SUBNET}.1')
        self.ws = Host(self.prefix + 'b', self.prefix + 'b', f'{SUBNET}.2')
        self._made: List[str] = []

    @classmethod
    def create(cls, prefix: Optional[str] = None) -> 'HostPair':
        """Make both namespaces and the link; on any failure undo what was made and raise."""
        pair = cls(prefix)
        try:
            for host in (pair.exo, pair.ws):
                _ip('netns', 'add', host.netns)
                pair._made.append(host.netns)
            _ip('link', 'add', pair.exo.device, 'type', 'veth', 'peer', 'name', pair.ws.device)
            for host in (pair.exo, pair.ws):
                _ip('link', 'set', host.device, 'netns', host.netns)
                _ip('-n', host.netns, 'addr', 'add', f'{host.address}/24', 'dev', host.device)
                _ip('-n', host.netns, 'link', 'set', 'lo', 'up')
                _ip('-n', host.netns, 'link', 'set', host.device, 'up')
                _ip('-n', host.netns, 'route', 'add', '224.0.0.0/4', 'dev', host.device)
        except Exception:
            pair.destroy()
            raise
        return pair

    def destroy(self) -> None:
        """Delete the namespaces made (the veth pair goes with them); stop their processes first."""
        while self._made:
            subprocess.run(['ip', 'netns', 'del', self._made.pop()], capture_output=True,
                           timeout=30)
        subprocess.run(['ip', 'link', 'del', self.exo.device], capture_output=True, timeout=30)
