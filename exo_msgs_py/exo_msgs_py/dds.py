"""Fast DDS set-up shared by every process of the suite: user data over UDP loopback.

Under ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST rmw_fastrtps always adds Fast DDS's shared-memory
transport. There, a publish to a subscriber process that was killed (SIGKILL, OOM, segfault)
in the middle of a receive can block for good: Fast DDS 2.14.5 waits in
`SharedMemManager::Port::regenerate_port` on an interprocess mutex the dead process held, and
the blocked rclpy publish holds the GIL, so the whole node stops (seen once in 454 SIGKILLed
recorders). A hardware bridge must not freeze because a recorder crashed, and the suite's
messages are small, so its participants take user data on UDPv4 loopback instead: the packaged
profile sets their default unicast locator. A profile the user chose is kept.
"""
from __future__ import annotations

import os
from pathlib import Path
from typing import MutableMapping

__all__ = ['PROFILE_ENV', 'PROFILE_PATH', 'configure_environment']

PROFILE_ENV = 'FASTRTPS_DEFAULT_PROFILES_FILE'
PROFILE_PATH = Path(__file__).resolve().with_name('fastdds_udp_user_data.xml')
# variables and the file by which Fast DDS 2.x / 3.x find a user's own profile
_USER_PROFILE_ENVS = (PROFILE_ENV, 'FASTDDS_DEFAULT_PROFILES_FILE')
_CWD_PROFILE = 'DEFAULT_FASTRTPS_PROFILES.xml'


def configure_environment(env: MutableMapping[str, str] = os.environ,
                          cwd: Path | None = None) -> bool:
    """Point Fast DDS at the suite's profile in `env`; True when set, False when left alone.

    Left alone: another RMW implementation, a profile file named by the user (variable or
    DEFAULT_FASTRTPS_PROFILES.xml in the working directory), or a missing packaged profile.
    Call it before rclpy.init: Fast DDS reads the variable when the participant is created.
    """
    if not env.get('RMW_IMPLEMENTATION', 'rmw_fastrtps_cpp').startswith('rmw_fastrtps'):
        return False
    if any(env.get(name) for name in _USER_PROFILE_ENVS):
        return False
    if ((cwd or Path.cwd()) / _CWD_PROFILE).is_file() or not PROFILE_PATH.is_file():
        return False
    env[PROFILE_ENV] = str(PROFILE_PATH)
    return True
