"""Fast DDS set-up shared by every process of the suite: user data over UDP, not shared memory.

Under ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST rmw_fastrtps always adds Fast DDS's shared-memory
transport, and on its defaults (SUBNET) Fast DDS builds one too. There, a publish to a
subscriber process that was killed (SIGKILL, OOM, segfault) in the middle of a receive can
block for good: Fast DDS 2.14.5 waits in `SharedMemManager::Port::regenerate_port` on an
interprocess mutex the dead process held, and the blocked rclpy publish holds the GIL, so the
whole node stops (seen once in 454 SIGKILLed recorders). A hardware bridge must not freeze
because a recorder crashed, and the suite's messages are small, so its participants take user
data on UDPv4 through a packaged profile chosen for the discovery range:

- LOCALHOST (or ROS_LOCALHOST_ONLY=1) without static peers, and OFF: `fastdds_udp_user_data.xml`,
  user data on UDPv4 loopback;
- SUBNET (the default), SYSTEM_DEFAULT, or LOCALHOST with ROS_STATIC_PEERS:
  `fastdds_udp_interfaces.xml`, user data on UDPv4 over every interface of the machine, so
  other hosts reach the suite's subscribers. It replaces the built-in transports (shared
  memory among them) by one UDPv4 transport; under LOCALHOST, where rmw_fastrtps adds shared
  memory itself, its interface-less UDPv4 default locator still announces no shared-memory one.

A profile the user chose is kept; a variable that names one of the packaged profiles is the
suite's own choice, made again for the range in force.
"""
from __future__ import annotations

import os
from pathlib import Path
from typing import List, Mapping, MutableMapping, Optional

__all__ = ['PROFILE_ENV', 'PROFILE_PATH', 'INTERFACES_PROFILE_PATH', 'configure_environment',
           'describe', 'discovery_range', 'profile_for', 'static_peers']

PROFILE_ENV = 'FASTRTPS_DEFAULT_PROFILES_FILE'
PROFILE_PATH = Path(__file__).resolve().with_name('fastdds_udp_user_data.xml')
INTERFACES_PROFILE_PATH = Path(__file__).resolve().with_name('fastdds_udp_interfaces.xml')
# variables and the file by which Fast DDS 2.x / 3.x find a user's own profile
_USER_PROFILE_ENVS = (PROFILE_ENV, 'FASTDDS_DEFAULT_PROFILES_FILE')
_CWD_PROFILE = 'DEFAULT_FASTRTPS_PROFILES.xml'
_RANGES = ('OFF', 'LOCALHOST', 'SUBNET', 'SYSTEM_DEFAULT')


def _packaged() -> tuple:
    return (str(PROFILE_PATH), str(INTERFACES_PROFILE_PATH))


def discovery_range(env: Mapping[str, str] = os.environ) -> str:
    """The discovery range rcl (Jazzy) derives from `env`: OFF, LOCALHOST, SUBNET or SYSTEM_DEFAULT.

    ROS_LOCALHOST_ONLY=1 still wins; an unset or empty ROS_AUTOMATIC_DISCOVERY_RANGE is SUBNET
    and an unknown value LOCALHOST, as rcl decides them.
    """
    if env.get('ROS_LOCALHOST_ONLY', '').startswith('1'):
        return 'LOCALHOST'
    value = env.get('ROS_AUTOMATIC_DISCOVERY_RANGE', '')
    if not value:
        return 'SUBNET'
    return value if value in _RANGES else 'LOCALHOST'


def static_peers(env: Mapping[str, str] = os.environ) -> List[str]:
    """The peers rmw_fastrtps adds from ROS_STATIC_PEERS (';'-separated); none under
    ROS_LOCALHOST_ONLY=1 or a range other than LOCALHOST and SUBNET, where they are ignored."""
    if env.get('ROS_LOCALHOST_ONLY', '').startswith('1') or \
            discovery_range(env) not in ('LOCALHOST', 'SUBNET'):
        return []
    return [p.strip() for p in env.get('ROS_STATIC_PEERS', '').split(';') if p.strip()]


def profile_for(env: Mapping[str, str] = os.environ) -> Path:
    """The packaged profile that fits the discovery range and static peers of `env`.

    Also the profile for a tool outside the suite (rviz, `ros2 topic echo`) that should take
    data the way the suite does.
    """
    rng = discovery_range(env)
    if rng == 'OFF' or (rng == 'LOCALHOST' and not static_peers(env)):
        return PROFILE_PATH
    return INTERFACES_PROFILE_PATH


def _user_profile(env: Mapping[str, str], cwd: Path) -> Optional[str]:
    for name in _USER_PROFILE_ENVS:
        value = env.get(name)
        if value and value not in _packaged():
            return f'{value} ({name})'
    if (cwd / _CWD_PROFILE).is_file():
        return f'{cwd / _CWD_PROFILE}'
    return None


def _fast_dds(env: Mapping[str, str]) -> bool:
    return env.get('RMW_IMPLEMENTATION', 'rmw_fastrtps_cpp').startswith('rmw_fastrtps')


def configure_environment(env: MutableMapping[str, str] = os.environ,
                          cwd: Optional[Path] = None) -> bool:
    """Point Fast DDS at the suite's profile for the range in `env`; True when set, False if not.

    Left alone: another RMW implementation, a profile file named by the user (variable or
    DEFAULT_FASTRTPS_PROFILES.xml in the working directory), or a missing packaged profile.
    Call it before rclpy.init: Fast DDS reads the variable when the participant is created.
    """
    if not _fast_dds(env) or _user_profile(env, cwd or Path.cwd()) is not None:
        return False
    profile = profile_for(env)
    if not profile.is_file():
        return False
    env[PROFILE_ENV] = str(profile)
    return True


def describe(env: Mapping[str, str] = os.environ, cwd: Optional[Path] = None) -> str:
    """One line saying which DDS set-up `env` gives this process, for its start-up log."""
    rmw = env.get('RMW_IMPLEMENTATION', 'rmw_fastrtps_cpp')
    if not _fast_dds(env):
        return f'DDS: {rmw}; the suite leaves its transports to it (no Fast DDS profile applies)'
    peers = static_peers(env)
    where = f'discovery {discovery_range(env)}'
    if peers:
        where += f', static peers {";".join(peers)}'
    user = _user_profile(env, cwd or Path.cwd())
    if user is not None:
        return f'DDS: {rmw}, {where}; transports as the user profile {user} says'
    chosen = env.get(PROFILE_ENV, '')
    if chosen == str(PROFILE_PATH):
        return f'DDS: {rmw}, {where}; user data on UDPv4 loopback only (profile {chosen})'
    if chosen == str(INTERFACES_PROFILE_PATH):
        return (f'DDS: {rmw}, {where}; user data on UDPv4 over every interface, no shared '
                f'memory (profile {chosen})')
    profile = profile_for(env)
    why = 'not applied' if profile.is_file() else 'missing'
    return (f'DDS: {rmw}, {where}; Fast DDS defaults, shared memory included (packaged '
            f'profile {profile} {why})')
