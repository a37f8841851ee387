"""The DDS transport of the package's processes: UDP, no Fast DDS shared memory.

Fast DDS 2.14's shared-memory transport sleeps ``port_wait_timeout_ms`` (333 ms) in
``SharedMemGlobal::Port::healthy_check`` while it holds a lock the executor needs,
whenever a participant joins whose endpoints a node matches: the loop stops for 333 ms
and the controller trips ``sensor_timeout`` (docs/realtime.md, "The 0.33 s
stalls"). Over UDP no such wait exists. So, before ``rclpy.init``
creates the process's first participant, :func:`apply` sets, in ``os.environ``:

- discovery range SUBNET or unset (ROS's default): ``FASTDDS_BUILTIN_TRANSPORTS=UDPv4``;
- range LOCALHOST (or ``ROS_LOCALHOST_ONLY=1``): there rmw_fastrtps installs shared
  memory + UDP itself, whatever ``FASTDDS_BUILTIN_TRANSPORTS`` says, so the range
  becomes SYSTEM_DEFAULT (rmw then uses the Fast DDS profile as it is) and
  ``FASTRTPS_DEFAULT_PROFILES_FILE`` the package's ``config/fastdds_udp_localhost.xml``:
  UDPv4 on 127.0.0.1 only, discovery by unicast to 127.0.0.1 as rmw's LOCALHOST does,
  so still nothing leaves the host. Such a process discovers and talks to a plain
  LOCALHOST participant (``ros2`` CLI) over UDP on the loopback.

The user's own choice wins: with any of :data:`USER_SETTINGS` set, another
``RMW_IMPLEMENTATION``, static peers with LOCALHOST, range OFF or SYSTEM_DEFAULT,
or ``PTSS_DDS_DEFAULTS=0``, nothing changes. Fast DDS reads its profile file once per
process, at the first participant: apply this in an entry point's ``main`` only,
never in a process that may already have one (a test's: :func:`apply` then refuses
when it can tell, :func:`had_participant`). The choice is kept in
``PTSS_DDS_TRANSPORT`` (for /diagnostics, and inherited by child processes).

This module imports no rclpy.
"""
from __future__ import annotations

from collections.abc import Callable, Mapping, MutableMapping
from dataclasses import dataclass, field
import os
from pathlib import Path

OPT_OUT = 'PTSS_DDS_DEFAULTS'
"""``PTSS_DDS_DEFAULTS=0``: leave the transport to Fast DDS and rmw."""
CHOSEN = 'PTSS_DDS_TRANSPORT'
"""Where :func:`apply` records its choice: :func:`transport` reads it."""
USER_SETTINGS = ('FASTDDS_BUILTIN_TRANSPORTS', 'FASTRTPS_DEFAULT_PROFILES_FILE',
                 'FASTDDS_DEFAULT_PROFILES_FILE', 'RMW_FASTRTPS_USE_QOS_FROM_XML')
"""Fast DDS settings of the user's: any of them set, the transport is theirs."""
PROFILE = 'fastdds_udp_localhost.xml'
HERE = Path(__file__).resolve()
PROFILE_DIRS = tuple(d for d in (
    HERE.parents[2] / 'config',  # the source tree, pip -e, colcon --symlink-install
    # colcon install (the package's share directory, where the prefix is deep enough)
    HERE.parents[5] / 'share' / 'ptss_aftc' / 'config' if len(HERE.parents) > 5 else None)
    if d is not None)
"""Where the profile is looked for: beside the package, or in its share directory
(``<prefix>/lib/pythonX.Y/site-packages/ptss_aftc/ros`` → ``<prefix>/share/ptss_aftc``)."""


@dataclass(frozen=True)
class Choice:
    """What :func:`choose` decided: ``transport`` (the /diagnostics value), ``reason``
    (for the start-up log line) and the environment ``changes`` (None: remove)."""

    transport: str
    reason: str
    changes: dict[str, str | None] = field(default_factory=dict)

    def line(self) -> str:
        """The start-up log line."""
        set_ = ', '.join(f'{k}={v}' if v is not None else f'{k} unset'
                         for k, v in self.changes.items())
        return (f'DDS transport: {self.transport}; {self.reason}'
                + (f' ({set_}; {OPT_OUT}=0 keeps Fast DDS\'s own)' if set_ else ''))


def find_profile(dirs: tuple[Path, ...] = PROFILE_DIRS) -> Path | None:
    """The package's Fast DDS profile, or None if it is in none of ``dirs``."""
    return next((d / PROFILE for d in dirs if (d / PROFILE).is_file()), None)


def choose(env: Mapping[str, str], profile: Path | None) -> Choice:
    """The transport for a process about to start with environment ``env``;
    ``profile``: the package's XML profile (None: not installed)."""
    if env.get(CHOSEN):
        return Choice(env[CHOSEN], 'inherited from the parent process')
    if env.get(OPT_OUT, '1') == '0':
        return Choice("Fast DDS's", f'{OPT_OUT}=0')
    user = [k for k in USER_SETTINGS if env.get(k)]
    if user:
        return Choice("user's", f'{", ".join(user)} set')
    rmw = env.get('RMW_IMPLEMENTATION', '')
    if rmw not in ('', 'rmw_fastrtps_cpp'):
        return Choice(f"{rmw}'s", f'RMW_IMPLEMENTATION={rmw}')
    range_ = env.get('ROS_AUTOMATIC_DISCOVERY_RANGE', '')
    if env.get('ROS_LOCALHOST_ONLY') == '1':  # rcl honours it over the range
        range_ = 'LOCALHOST'
    if range_ in ('', 'SUBNET'):
        return Choice('udp (package default)', 'discovery range SUBNET, shared memory off',
                      {'FASTDDS_BUILTIN_TRANSPORTS': 'UDPv4'})
    if range_ != 'LOCALHOST':
        return Choice("Fast DDS's", f'discovery range {range_}')
    if env.get('ROS_STATIC_PEERS'):
        return Choice("Fast DDS's (shared memory on)",
                      'LOCALHOST with ROS_STATIC_PEERS: a loopback-only profile would cut '
                      'the peers off')
    if profile is None:
        return Choice("Fast DDS's (shared memory on)",
                      f'LOCALHOST, and {PROFILE} is not installed beside the package')
    changes: dict[str, str | None] = {'ROS_AUTOMATIC_DISCOVERY_RANGE': 'SYSTEM_DEFAULT',
                                      'FASTRTPS_DEFAULT_PROFILES_FILE': str(profile)}
    if 'ROS_LOCALHOST_ONLY' in env:
        changes['ROS_LOCALHOST_ONLY'] = None
    return Choice('udp loopback (package default)',
                  'discovery range LOCALHOST: UDPv4 on 127.0.0.1 only, shared memory off',
                  changes)


def had_participant(task_dir: Path = Path('/proc/self/task')) -> bool:
    """Whether this process has, or had, a Fast DDS participant: a thread named
    ``dds.*`` (a live participant's, or the shared-memory watchdog, which outlives
    them). False where /proc is not there."""
    try:
        tasks = list(task_dir.iterdir())
    except OSError:
        return False
    for task in tasks:
        try:
            if (task / 'comm').read_text().startswith('dds.'):
                return True
        except OSError:  # the thread has ended meanwhile
            pass
    return False


def apply(environ: MutableMapping[str, str] | None = None,
          participants: Callable[[], bool] = had_participant) -> Choice:
    """Choose (:func:`choose`) for ``environ`` (default ``os.environ``) and make the
    changes there, recording the choice in :data:`CHOSEN`. In a process that has had
    a participant already (``participants()``) nothing changes: Fast DDS has read
    its profile file, and a new range without the profile would reach the network."""
    environ = os.environ if environ is None else environ
    if participants():  # not recorded: a child process chooses for itself
        return Choice('unchanged', 'this process has had a DDS participant already')
    choice = choose(environ, find_profile())
    for key, value in choice.changes.items():
        if value is None:
            environ.pop(key, None)
        else:
            environ[key] = value
    environ[CHOSEN] = choice.transport
    return choice


def transport(environ: Mapping[str, str] | None = None) -> str:
    """The /diagnostics value: what :func:`apply` chose for this process."""
    environ = os.environ if environ is None else environ
    return environ.get(CHOSEN, 'not chosen by ptss_aftc (no entry point)')
