"""The ~0.33 s stalls of the two-process loop: find them, and test them against the
Fast DDS participant announcement period.

Runs the controller (``config/aftc_controller_no_rt.yaml``) and the simulator
(``config/els_simulator.yaml``) in real time, as their entry points, plus an observer
in this process that logs every ``els/joint_states`` sample (receive time and header
stamp) and every ``els/motor_voltage`` (receive time); every ``--visit`` s a short-lived
"visitor" process joins the graph with a node (subscriptions, publishers, a parameter
service call), as a loading test or ``ros2 topic echo`` does. At the end:

- simulator stalls: gaps in the header stamps of ``els/joint_states`` (the simulator
  did not publish);
- observer stalls: gaps in the receive times of ``els/joint_states`` whose stamps have
  none (the samples were published on time and heard late);
- controller stalls: gaps in the receive times of ``els/motor_voltage`` outside the
  observer's own stalls;
- for each process, the spacing of its stall onsets modulo its participant
  announcement period (``--announcement`` for the children, default 3 s, Fast DDS's
  own; another value is set through a Fast DDS XML profile for the children only, so
  the observer keeps 3 s and is folded by that), and the page faults counted in it.

``--env NAME=VALUE`` sets a variable for every participant (the nodes, the visitors,
the observer; e.g. the transports, ``FASTDDS_BUILTIN_TRANSPORTS=UDPv4`` with
``ROS_AUTOMATIC_DISCOVERY_RANGE=SUBNET``: with LOCALHOST rmw_fastrtps keeps shared
memory whatever the variable says). ``--visitor bare`` makes each visitor a node with
one subscription to a topic of its own (nothing of the loop's); ``--sniff`` (root) logs
the discovery traffic on ``lo`` meanwhile (``bench.investigations.rtps_sniff``) and
reports, for each stall, the age of the youngest participant that sent a packet in the
80 ms before it.

Usage: ``python -m bench.investigations.stalls [--seconds 300] [--announcement 3]
[--visit 4] [--visitor loop|bare] [--env NAME=VALUE ...] [--transport default|shm]
[--priority N] [--sniff] [--output results/stalls.md]``. ``--transport shm`` runs the nodes and the observer
with Fast DDS's shared memory (``PTSS_DDS_DEFAULTS=0``) instead of the package's UDP
default (``ptss_aftc.ros.dds``).
"""
from __future__ import annotations

import argparse
import os
from pathlib import Path
import struct
import subprocess
import sys
import tempfile
import time

from bench.investigations.rtps_sniff import Discovery, read_log
from bench.nodes import (PROFILES, ROOT, SIMULATOR_YAML, TRANSPORTS, check_children, clean_env,
                         start_children, stop_and_read_first_log, stop_children, use_transport)
from bench.output import load_average, private_domain, publish, table_head

STALL_S = 0.25      # a gap this long counts as a stall (the loop's ordinary gaps are < 0.15 s)
FASTDDS_DEFAULT_ANNOUNCEMENT = 3.0  # s: Fast DDS's leaseDuration_announcementperiod
VISITOR = '''
import time
import rclpy
from rclpy.node import Node
from rclpy.qos import QoSProfile, ReliabilityPolicy
from rcl_interfaces.srv import ListParameters
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64
rclpy.init()
node = Node('stall_visitor')
qos = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE)
for topic, kind in (('els/joint_states', JointState), ('els/motor_voltage', Float64)):
    node.create_subscription(kind, topic, lambda m: None, qos, raw=True)
node.create_publisher(Float64, 'load/torque_reference', qos)
client = node.create_client(ListParameters, '/aftc_controller/list_parameters')
if client.wait_for_service(timeout_sec=2.0):
    rclpy.spin_until_future_complete(node, client.call_async(ListParameters.Request()),
                                     timeout_sec=2.0)
end = time.monotonic() + 2.0
while time.monotonic() < end:
    rclpy.spin_once(node, timeout_sec=0.05)
'''
BARE_VISITOR = '''
import time
import rclpy
from rclpy.node import Node
from std_msgs.msg import Float64
rclpy.init()
node = Node('stall_visitor_bare')
node.create_subscription(Float64, 'stall_visitor/unrelated', lambda m: None, 10)
end = time.monotonic() + 4.0
while time.monotonic() < end:
    rclpy.spin_once(node, timeout_sec=0.05)
'''
VISITORS = {'loop': VISITOR, 'bare': BARE_VISITOR}
YOUNG = 3.2  # s: a participant this young is still being discovered (announcements 3 s apart)
PROFILE = '''<?xml version="1.0" encoding="UTF-8" ?>
<profiles xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <participant profile_name="bench_stalls" is_default_profile="true">
    <rtps><builtin><discovery_config>
      <leaseDuration><sec>{lease}</sec></leaseDuration>
      <leaseAnnouncement><sec>{announce}</sec></leaseAnnouncement>
    </discovery_config></builtin></rtps>
  </participant>
</profiles>
'''


def gaps(times: list[float], limit: float = STALL_S) -> list[tuple[float, float]]:
    """(onset, length) in s of every gap longer than ``limit`` in sorted ``times``."""
    return [(a, b - a) for a, b in zip(times, times[1:]) if b - a > limit]


def overlaps(gap: tuple[float, float], others: list[tuple[float, float]]) -> bool:
    return any(o < gap[0] + gap[1] and gap[0] < o + d for o, d in others)


def phase(onsets: list[float], period: float) -> list[float]:
    """Spacing of each onset from the first, modulo ``period``, folded to (-P/2, P/2]."""
    out = []
    for t in onsets[1:]:
        r = (t - onsets[0]) % period
        out.append(r - period if r > period / 2 else r)
    return out


def faults(pid: int) -> tuple[int, int]:
    """(minor, major) page faults of process ``pid`` so far (/proc/PID/stat)."""
    with open(f'/proc/{pid}/stat', encoding='ascii') as fh:
        fields = fh.read().rsplit(')', 1)[1].split()
    return int(fields[7]), int(fields[9])


def faults_in(gap: tuple[float, float], series: list[tuple[float, int, int]]) -> tuple[int, int]:
    """(minor, major) faults counted from just before ``gap`` to just after it."""
    before = [r for r in series if r[0] <= gap[0]][-1:] or series[:1]
    after = [r for r in series if r[0] >= gap[0] + gap[1]][:1] or series[-1:]
    if not before or not after:
        return 0, 0
    return after[0][1] - before[0][1], after[0][2] - before[0][2]


def hunt(seconds: float, announcement: float, visit: float, visitor_code: str = VISITOR,
         sniff_log: Path | None = None, env: dict[str, str] | None = None,
         transport: str = 'default', priority: int = 0) -> dict:
    import rclpy
    from rclpy.experimental import EventsExecutor
    from rclpy.node import Node
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    from sensor_msgs.msg import JointState
    from std_msgs.msg import Float64

    env_extra: dict[str, str] = dict(env or {})
    os.environ.update(env or {})  # the observer too, before its participant exists
    # The nodes and the observer; the visitors are plain rclpy, as a user's tools are.
    chosen = use_transport(transport)
    rt = ['-p', f'realtime.priority:={priority}'] if priority else []
    tmp = tempfile.TemporaryDirectory()
    if announcement != FASTDDS_DEFAULT_ANNOUNCEMENT:
        xml = Path(tmp.name) / 'announce.xml'
        xml.write_text(PROFILE.format(announce=int(announcement), lease=int(4 * announcement)))
        env_extra['FASTRTPS_DEFAULT_PROFILES_FILE'] = str(xml)

    def child_env() -> dict[str, str]:
        return {**clean_env(), **env_extra}

    sniffer = None
    if sniff_log is not None:  # before the children: it sees them join too
        sniffer = subprocess.Popen([sys.executable, '-m', 'bench.investigations.rtps_sniff',
                                    str(sniff_log), str(seconds + 120.0)], cwd=ROOT,
                                   stdout=subprocess.DEVNULL)
    procs, logs = start_children([
        [sys.executable, '-m', 'ptss_aftc.ros.controller_node', '--ros-args',
         '--params-file', str(PROFILES['no_rt']), *rt],
        [sys.executable, '-m', 'ptss_sim.ros.simulator_node', '--ros-args',
         '--params-file', str(SIMULATOR_YAML), *rt]], env=env_extra)
    ctx = rclpy.Context()
    rclpy.init(context=ctx)
    samples: list[tuple[float, bytes]] = []
    voltages: list[float] = []
    visits = 0
    try:
        node = Node('stall_observer', context=ctx)
        qos = QoSProfile(depth=1000, reliability=ReliabilityPolicy.BEST_EFFORT)
        mono = time.monotonic
        node.create_subscription(JointState, 'els/joint_states',
                                 lambda b: samples.append((mono(), b)), qos, raw=True)
        node.create_subscription(Float64, 'els/motor_voltage', lambda b: voltages.append(mono()),
                                 qos, raw=True)
        executor = EventsExecutor(context=ctx)
        executor.add_node(node)
        t0 = mono()
        next_visit = t0 + visit
        visitor = None
        fault_series: dict[str, list[tuple[float, int, int]]] = {'controller': [], 'simulator': []}
        next_faults = t0
        while mono() - t0 < seconds:
            executor.spin_once(timeout_sec=0.01)
            if mono() >= next_faults:  # reading /proc/PID/stat does not stop the process
                for name, proc in zip(fault_series, procs):
                    fault_series[name].append((mono() - t0, *faults(proc.pid)))
                next_faults += 0.05
            if visitor is not None and visitor.poll() is not None:
                visitor = None
            if visitor is None and mono() >= next_visit:
                visitor = subprocess.Popen([sys.executable, '-c', visitor_code],
                                           env=child_env(), stdout=subprocess.DEVNULL,
                                           stderr=subprocess.DEVNULL)
                visits += 1
                next_visit = mono() + visit
            check_children(procs, logs)
        if visitor is not None:
            stop_children([visitor])
        executor.shutdown()
    finally:
        rclpy.try_shutdown(context=ctx)
        ctl_log = stop_and_read_first_log(procs, logs)
        tmp.cleanup()
        if sniffer is not None:
            stop_children([sniffer])
    received = [t - t0 for t, _ in samples]
    # Header stamp (sec, nanosec) right after the 4-byte CDR encapsulation header.
    stamps = [sec + nsec * 1e-9 for sec, nsec in (struct.unpack_from('<iI', b, 4)
                                                   for _, b in samples)]
    shift = received[0] - stamps[0] if stamps else 0.0
    simulator = gaps([s + shift for s in stamps])
    # Samples stamped on time but heard late: the observer itself stalled.
    observer = [g for g in gaps(received) if not overlaps(g, simulator)]
    return {'seconds': seconds, 'announcement': announcement, 'visits': visits, 't0': t0,
            'env': dict(env or {}), 'transport': transport, 'chosen': chosen,
            'priority': priority,
            'samples': len(samples), 'voltages': len(voltages),
            'simulator': simulator,
            'controller': [g for g in gaps([t - t0 for t in voltages])
                           if not overlaps(g, observer)],
            'observer': observer, 'faults': fault_series,
            'trips': [ln[-160:] for ln in ctl_log.splitlines() if 'TRIPPED' in ln],
            'packets': read_log(sniff_log) if sniff_log is not None else None}


def report(r: dict) -> str:
    p = r['announcement']
    lines = [f'# Stalls of the two-process loop ({r["seconds"]:g} s, participant announcement '
             f'period {p:g} s)', '',
             f'{time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime())}; load average at the end '
             f'{load_average()}; {r["samples"]} samples, {r["voltages"]} voltages heard; '
             f'{r["visits"]} visitor processes. A stall: no output for > {STALL_S * 1e3:.0f} ms. '
             f'Onsets count from CLOCK_MONOTONIC {r["t0"]:.6f} s (to align other records).'
             + ''.join(f' Every participant ran with `{k}={v}`.'
                       for k, v in r.get('env', {}).items())
             + (f' `--transport {r["transport"]}`: the nodes and the observer had '
                f'"{r["chosen"]}"; the visitors are plain rclpy (LOCALHOST: shared memory).'
                if 'transport' in r else '')
             + (f' The nodes ran at SCHED_FIFO priority {r["priority"]} (`--priority`).'
                if r.get('priority') else ''),
             '', *table_head('process', 'stalls', 'lengths (ms)', 'onsets (s)',
                             'onset spacing from the first, mod its announcement period (s)',
                             'page faults in each stall (minor/major)', 'major faults, whole run')]
    for name in ('simulator', 'controller', 'observer'):
        g = r[name]
        on = [t for t, _ in g]
        series = r['faults'].get(name, [])
        inside = ', '.join('%d/%d' % faults_in(x, series) for x in g) if series else '—'
        total = f'{series[-1][2] - series[0][2]}' if series else '—'
        # The profile applies to the children only: the observer keeps Fast DDS's default.
        own = p if name != 'observer' else FASTDDS_DEFAULT_ANNOUNCEMENT
        lines.append(f'| {name} | {len(g)} | {", ".join(f"{d * 1e3:.0f}" for _, d in g)} | '
                     f'{", ".join(f"{t:.3f}" for t in on)} | '
                     f'mod {own:g} s: {", ".join(f"{x:+.3f}" for x in phase(on, own))} | '
                     f'{inside} | {total} |')
    lines += ['', f'Controller trips: {len(r["trips"])}' +
              (f'; first: `{r["trips"][0]}`' if r['trips'] else '')]
    if r.get('packets') is not None:
        lines += ['', sniffed(r)]
    return '\n'.join(lines) + '\n'


def sniffed(r: dict) -> str:
    """The discovery traffic before each stall, from the ``--sniff`` log, against the
    chance level (the same test every 0.1 s of the run)."""
    d = Discovery(r['packets'])
    t0 = r['t0']
    chance = d.share_young([t0 + k * 0.1 for k in range(int(r['seconds'] * 10))], YOUNG)
    out = [f'Discovery traffic on lo (`--sniff`): {len(d.packets)} RTPS packets from '
           f'{len({p.prefix for p in d.packets})} participants. Per stall, the age (s) of the '
           f'youngest participant that sent a packet in the 80 ms before its onset; at any '
           f'time of the run (every 0.1 s) one younger than {YOUNG:g} s did {chance:.0%} of '
           f'the time:']
    for name in ('simulator', 'controller', 'observer'):
        ages = [d.youngest_sender(t0 + on) for on, _ in r[name]]
        young = sum(1 for a in ages if a is not None and a < YOUNG)
        out.append(f'- {name}: {young} of {len(ages)} below {YOUNG:g} s ('
                   + ', '.join('—' if a is None else f'{a:.2f}' for a in ages) + ')')
    return '\n'.join(out)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog='python -m bench.investigations.stalls',
                                     description=__doc__.split('\n')[0])
    parser.add_argument('--seconds', type=float, default=300.0)
    parser.add_argument('--announcement', type=float, default=FASTDDS_DEFAULT_ANNOUNCEMENT,
                        help='participant announcement period of the children (s, whole)')
    parser.add_argument('--visit', type=float, default=4.0,
                        help='a visitor process joins every VISIT s (0: none)')
    parser.add_argument('--visitor', choices=sorted(VISITORS), default='loop',
                        help="what a visitor is: 'loop' (the loop's topics, a parameter "
                        "call) or 'bare' (one unrelated subscription)")
    parser.add_argument('--env', action='append', default=[], metavar='NAME=VALUE',
                        help='an environment variable for every participant (the nodes, '
                        'the visitors, the observer), e.g. FASTDDS_BUILTIN_TRANSPORTS=UDPv4')
    parser.add_argument('--transport', choices=TRANSPORTS, default='default',
                        help="the nodes' and the observer's DDS transport: the package "
                        "default (ptss_aftc.ros.dds, UDP) or shm (Fast DDS's shared memory)")
    parser.add_argument('--priority', type=int, default=0,
                        help="the nodes' realtime.priority (SCHED_FIFO; 0: none): a loaded "
                        "machine then cannot starve them, and what stalls them is DDS")
    parser.add_argument('--sniff', action='store_true',
                        help='log the discovery traffic on lo meanwhile (root)')
    parser.add_argument('--output', type=Path, default=ROOT / 'results' / 'stalls.md')
    args = parser.parse_args(argv)
    env = dict(kv.split('=', 1) for kv in args.env if '=' in kv)
    if len(env) != len(args.env):
        parser.error(f'--env takes NAME=VALUE, got {args.env}')
    if args.visit <= 0:
        args.visit = float('inf')
    private_domain()
    with tempfile.TemporaryDirectory() as tmp:
        log = Path(tmp) / 'rtps.log' if args.sniff else None
        publish(report(hunt(args.seconds, args.announcement, args.visit,
                            VISITORS[args.visitor], log, env, args.transport,
                            args.priority)), args.output)
    return 0


if __name__ == '__main__':
    sys.exit(main())
