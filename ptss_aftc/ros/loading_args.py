"""``loading_test``'s command line: its parser, the scenario its arguments ask for, and
who plays it."""
from __future__ import annotations

import argparse
from dataclasses import replace
import math
from pathlib import Path
import textwrap

from ptss_aftc.cli import OneLineParser
from ptss_aftc.loading.play import EndPhase
from ptss_aftc.ros.fresh_start import CARRIED_OVER, FRESH
from ptss_aftc.loading.scenarios import (SCENARIOS, Scenario, ScenarioError, get_scenario,
                                         load_csv_scenario)

MAX_SATURATION = 0.05
"""Default --max-saturation (s): a test whose voltage sat at the limit for a longer
unbroken stretch is INVALID (the controller's own loss_of_control.saturation_time is
50 ms too, but it can be disabled or raised)."""


_EPILOG = """\
what it looks for, in its own namespace (the root one unless --ros-args -r __ns:=NS):
  NS/aftc_controller    the controller (--controller-node NAME: another name, or /ns/name as
                        it is): its parameter services, NS/aftc_controller/reset (--reset)
                        and its status "aftc_controller: torque loop" on /diagnostics
  NS/els/joint_states   exactly one publisher: the simulator (els_simulator) or the rig
  /clock                --mode lockstep: the simulator with lockstep: true
It plays on NS/actuator/command and NS/load/torque_reference, records them with
NS/els/joint_states, NS/els/motor_voltage, NS/actuator/joint_states, NS/aftc/internal and
/diagnostics; its own nodes are NS/loading_test and NS/scenario_driver.

ROS arguments (everything after --ros-args goes to ROS), e.g. the rig in namespace /rig1:
  loading_test extra_torque --bag results/rig1_et --ros-args -r __ns:=/rig1
"""


def parser() -> argparse.ArgumentParser:
    p = OneLineParser(prog='loading_test', description=textwrap.fill('Play a loading-test '
                'scenario into the ELS loop (simulator or rig), record the interface topics '
                'into a rosbag2 bag and print eM, eF and RMS of the torque error.', 92),
                epilog=_EPILOG,
                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument('scenario', nargs='?', metavar='SCENARIO',
                   help=f'built-in scenario: {", ".join(sorted(SCENARIOS))}')
    p.add_argument('--csv', metavar='FILE', help='scenario from a CSV with columns t, theta_d, '
                   'xd (s, rad, N·m), instead of SCENARIO')
    p.add_argument('--period', type=float, metavar='S', help='period t_p of eF (s); required '
                   'with --csv, default for a built-in scenario: its own')
    p.add_argument('--duration', type=float, metavar='S', help='test duration (s, at least two '
                   'periods); default: the scenario\'s')
    p.add_argument('--bag', metavar='PATH', help='new bag directory (default: '
                   'loading_test_<scenario>_<date-time>)')
    p.add_argument('--storage', choices=('mcap', 'sqlite3'), default='mcap')
    p.add_argument('--mode', choices=('lockstep', 'realtime'), default='realtime',
                   help='lockstep: follow the simulator\'s /clock (use_sim_time); realtime: '
                   'wall clock, for the real-time simulator or a rig (default)')
    p.add_argument('--player', choices=('auto', 'nodes', 'driver'), default='auto',
                   help='who plays the set-points: nodes = the simulator (θd) and the '
                   'controller (xd, reference.mode scenario) on their own clocks, armed by one '
                   'request on loading/play (real time only); driver = this process publishes '
                   'them at rate_hz; auto (default): nodes in real time against a controller '
                   'with reference.mode scenario, else driver')
    p.add_argument('--record-all', action='store_true', help='with the nodes playing, '
                   'record the 2 kHz topics too (els/joint_states, els/motor_voltage, the '
                   'set-points, aftc/internal, actuator/joint_states), best effort: by '
                   'default the test records the controller\'s aftc/loop_record blocks, '
                   'which hold each tick, and /diagnostics; a Python recorder taking the '
                   '2 kHz topics beside a 2 kHz loop on a small machine falls behind and may '
                   'lose blocks too (the run is then INVALID)')
    p.add_argument('--controller-node', default='aftc_controller', metavar='NAME',
                   help='node whose parameters are stored in the bag (default: %(default)s)')
    p.add_argument('--reset', action='store_true', help='clear a latched trip of the '
                   'controller through its ~/reset before the test (default: refuse to run '
                   'on a tripped controller, naming the cause)')
    start = p.add_mutually_exclusive_group()
    start.add_argument('--fresh', dest='start', action='store_const', const=FRESH,
                       default=FRESH, help='reset the controller\'s adaptive state (λ̂, T̂c, '
                       'Ĵm, B̂m, κ̂; a PID\'s integral) through its ~/reset_adaptation just '
                       'before the first set-point (default: a loading test is a '
                       'measurement that must repeat, and the paper\'s experiments start '
                       'from λ0; a latched trip is not cleared)')
    start.add_argument('--carry-over', dest='start', action='store_const', const=CARRIED_OVER,
                       help='start from the adaptive state the previous test left (to study '
                       'learning across tests); the bag records it either way')
    p.add_argument('--end-ramp', type=float, default=EndPhase.ramp, metavar='S',
                   help='after the scenario, ramp the set-points to 0 over S s '
                   '(default: %(default)s)')
    p.add_argument('--end-hold', type=float, default=EndPhase.hold, metavar='S',
                   help='then hold them at 0 for S s before ending the test '
                   '(default: %(default)s)')
    p.add_argument('--max-saturation', type=float, default=MAX_SATURATION, metavar='S',
                   help='a test whose voltage sat at the limit (|u| >= 0.999·voltage_limit) '
                   'for an unbroken stretch longer than S s (counted in control periods, '
                   '1/rate_hz) is INVALID (default: %(default)s s)')
    p.add_argument('--wait', type=float, default=10.0, metavar='S',
                   help='wall time to wait for the controller, the sensors and /clock '
                   '(default: %(default)s s)')
    return p


def scenario_of(args: argparse.Namespace) -> Scenario:
    """The scenario the arguments ask for.

    Raises:
        ScenarioError: neither or both of SCENARIO and --csv, unknown name, bad file,
            period or duration.
    """
    if (args.scenario is None) == (args.csv is None):
        raise ScenarioError('give exactly one of SCENARIO or --csv FILE')
    if args.period is not None and not (math.isfinite(args.period) and args.period > 0.0):
        raise ScenarioError(f'--period must be a finite number > 0 s, got {args.period!r}')
    if args.csv is not None:
        if args.period is None:
            raise ScenarioError('--csv needs --period S (the t_p of eF)')
        if not Path(args.csv).is_file():
            raise ScenarioError(f'no CSV file {args.csv}')
        scenario = load_csv_scenario(args.csv, args.period)
    else:
        scenario = get_scenario(args.scenario)
        if args.period is not None:
            scenario = replace(scenario, period=args.period)
    if args.duration is not None:
        scenario = scenario.with_duration(args.duration)
    return scenario


def nodes_play(args: argparse.Namespace, parameters: dict) -> bool:
    """Whether the nodes play the scenario (--player, or auto: real time against a
    controller with reference.mode scenario)."""
    if args.player == 'auto':
        return args.mode == 'realtime' and parameters.get('reference.mode') == 'scenario'
    return args.player == 'nodes'
