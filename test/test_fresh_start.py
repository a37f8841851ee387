"""Repeatable loading tests: the controller's ~/reset_adaptation on real DDS (test/fake_rig.py),
the bag's ``adaptive_state`` record and its table in bag_report, and back-to-back
lockstep loading tests against one controller process, fresh and carried over.
"""
from __future__ import annotations

import math
import os
from pathlib import Path
import subprocess
import sys

os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'

from lifecycle_msgs.msg import Transition  # noqa: E402
import pytest  # noqa: E402
from std_msgs.msg import Float64MultiArray  # noqa: E402
from std_srvs.srv import Trigger  # noqa: E402

from fake_rig import Rig  # noqa: E402
from node_procs import ROOT, clean_env, stop  # noqa: E402
from ros_domains import next_domain  # noqa: E402
from ptss_aftc.control.adaptive_state import (ADAPTIVE_STATE, adaptive_state,  # noqa: E402
                                              format_state, parse_state)
from ptss_aftc.control.control_input import INTERNAL_LABELS  # noqa: E402
from ptss_aftc.interface import AFTC_INTERNAL  # noqa: E402
from ptss_aftc.loading.bag_reader import read_bag  # noqa: E402
from ptss_aftc.loading.report import adaptive_section  # noqa: E402
from ptss_aftc.loading.report import main as bag_report  # noqa: E402
from ptss_aftc.ros.fresh_start import CARRIED_OVER, FRESH, StartState, adaptive_record  # noqa: E402
from ptss_aftc.ros.watch import ControllerStatus  # noqa: E402

pytestmark = [pytest.mark.ros, pytest.mark.slow]


def _initial(sup) -> dict[str, float]:
    g, m = sup.config.gains['aftc'], sup.config.model
    return {'lambda1_hat': g.lambda10, 'lambda2_hat': g.lambda20, 'Tc_hat': 0.0,
            'Jm_hat': m.Jm, 'Bm_hat': m.Bm, 'kappa_hat': 1.0,
            **{k: 0.0 for k in ADAPTIVE_STATE if k.startswith('theta_f')}}  # D12's weights


@pytest.fixture
def rig():
    # Without the D2 box λ̂1, λ̂2 move (at the default preset K1, K2 sit on its bound).
    r = Rig({'aftc.bound_gains': False})
    r.adapt_client = r.node.create_client(Trigger, 'aftc_controller/reset_adaptation')
    assert r.spin_until(r.adapt_client.service_is_ready, 10.0)
    yield r
    r.close()


def _reset_adaptation(rig) -> Trigger.Response:
    future = rig.adapt_client.call_async(Trigger.Request())
    assert rig.spin_until(future.done)
    return future.result()


def _track(rig, steps: int) -> None:
    for k in range(steps):
        rig.step(5.0 * math.sin(40.0 * rig.k * 5e-4), reference=0.0)


def test_reset_adaptation_puts_the_estimates_back_and_the_next_internal_shows_it(rig):
    internals = rig.record(AFTC_INTERNAL, Float64MultiArray, 'data')
    _track(rig, 200)
    moved = adaptive_state(rig.sup.core)
    initial = _initial(rig.sup)
    assert moved['lambda1_hat'] > initial['lambda1_hat'] and moved['Tc_hat'] > 0.0, moved
    answer = _reset_adaptation(rig)
    assert answer.success, answer.message
    assert adaptive_state(rig.sup.core) == initial
    now, was = answer.message.split(' (was ')
    assert parse_state(now) == initial and parse_state(was) == moved
    n = len(internals)
    rig.step(0.0, reference=0.0)
    assert rig.spin_until(lambda: len(internals) > n)
    lam1 = internals[-1][INTERNAL_LABELS.index('lambda1_hat')]
    # One tick of Eq. (37) from λ10 with |e1| inside the dead zone: the leak only.
    assert lam1 == pytest.approx(initial['lambda1_hat'], abs=1e-9)
    assert moved['lambda1_hat'] - initial['lambda1_hat'] > 1e-3


def test_reset_adaptation_leaves_a_trip_latched_and_is_refused_unless_active(rig):
    _track(rig, 50)
    assert rig.step(300.0) == 0.0 and rig.sup.trip[0] == 'torque_limit'
    answer = _reset_adaptation(rig)
    assert answer.success and answer.message.endswith('; still tripped by torque_limit')
    assert adaptive_state(rig.sup.core) == _initial(rig.sup)
    assert all(rig.step(10.0) == 0.0 for _ in range(20))  # still latched at 0 V
    assert rig.sup.trip[0] == 'torque_limit'
    assert rig.transition(Transition.TRANSITION_DEACTIVATE)
    answer = _reset_adaptation(rig)
    assert not answer.success and answer.message == 'refused: node is inactive, not active'


def test_diagnostics_carry_the_whole_adaptive_state_exactly(rig):
    while not rig.diagnostics and rig.k < 1100:  # 2 Hz of node time
        rig.step(5.0 * math.sin(40.0 * rig.k * 5e-4), reference=0.0)
    values = {kv.key: kv.value for kv in rig.diagnostics[-1].values}
    state = parse_state(values['adaptive_state'])
    assert list(state) == list(ADAPTIVE_STATE) and format_state(state) == values['adaptive_state']
    now = adaptive_state(rig.sup.core)  # a few ticks after the report
    assert state['Tc_hat'] > 0.0 and state == pytest.approx(now, rel=0.05)


# --- the record and the report ----------------------------------------------------------

def test_the_record_says_where_each_state_came_from_and_how_old_it_was():
    start = StartState(FRESH, {'lambda1_hat': 0.4},
                       'the aftc_controller/reset_adaptation answer', 1_000_000_000,
                       'adaptation reset to lambda1_hat=0.4 (was ...)')
    final = ControllerStatus(3_250_000_000, 'active', 'none', '', 0, 'running',
                             {'lambda1_hat': 0.5})
    rec = adaptive_record(start, final, 1_000_500_000, 3_000_000_000)
    assert rec['start_mode'] == 'fresh' and rec['quantities'] == list(ADAPTIVE_STATE)
    assert rec['start']['values'] == {'lambda1_hat': 0.4}
    assert rec['start']['age_s'] == pytest.approx(0.0005)
    assert rec['end'] == {'values': {'lambda1_hat': 0.5}, 'age_s': pytest.approx(0.25),
                          'source': "the controller's first /diagnostics"}
    assert rec['reset'].startswith('adaptation reset')
    none = adaptive_record(StartState(CARRIED_OVER), None, None, 0)
    assert none['end']['values'] == {} and none['start']['age_s'] is None


def test_the_report_section_tables_start_against_end_and_names_the_start():
    rec = {'start_mode': 'carried_over', 'quantities': list(ADAPTIVE_STATE),
           'start': {'values': {'lambda1_hat': 0.4, 'Tc_hat': 2.5}, 'source': 'its /diagnostics',
                     'age_s': 0.3},
           'end': {'values': {'lambda1_hat': 0.4, 'Tc_hat': 3.25}, 'source': 'first /diagnostics',
                   'age_s': 0.1}}
    text = '\n'.join(adaptive_section(rec))
    assert '## Adaptive state: started carried over' in text
    assert '| T̂c (N·m) | 2.5 | 3.25 |' in text and '| λ̂1 | 0.4 | 0.4 |' in text
    assert 'Start: its /diagnostics, 0.3000 s before the first set-point' in text
    assert adaptive_section(None) == []  # a bag recorded otherwise: no section
    assert adaptive_section('not a record') == []


# --- back-to-back lockstep loading tests ------------------------------------------------

def _loading_test(domain: str, bag: Path, *args: str) -> tuple[float, object]:
    proc = subprocess.run(
        [sys.executable, '-m', 'ptss_aftc.ros.loading_test', 'extra_torque', '--duration',
         '1.0', '--mode', 'lockstep', '--wait', '30', '--bag', str(bag), *args],
        env=clean_env(domain), cwd=ROOT, capture_output=True, text=True, timeout=180.0)
    assert proc.returncode == 0, proc.stderr
    (line,) = [x for x in proc.stdout.splitlines() if 'eF =' in x]
    return float(line.split('eF = ')[1].split()[0]), read_bag(bag)


def test_fresh_tests_repeat_where_a_carried_over_one_does_not(tmp_path):
    domain = str(next_domain())
    procs = [subprocess.Popen(
        [sys.executable, '-m', module, '--ros-args', *args], env=clean_env(domain), cwd=ROOT,
        stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL) for module, args in (
            # loop_delay 3, not auto (0 on sim time): the narrower box leaves the learned
            # friction and model more to do, which is what this test compares.
            ('ptss_aftc.ros.controller_node', ['-p', 'use_sim_time:=true',
                                               '-p', 'aftc.loop_delay:=3']),
            ('ptss_sim.ros.simulator_node', ['-p', 'lockstep:=true']))]
    try:
        ef1, bag1 = _loading_test(domain, tmp_path / 'fresh1')  # the default: fresh
        ef2, bag2 = _loading_test(domain, tmp_path / 'carried', '--carry-over')
        ef3, bag3 = _loading_test(domain, tmp_path / 'fresh2', '--fresh')
    finally:
        stop(procs)
    a1, a2, a3 = (b.metadata['adaptive_state'] for b in (bag1, bag2, bag3))
    assert [a['start_mode'] for a in (a1, a2, a3)] == ['fresh', 'carried_over', 'fresh']
    assert a1['start']['values'] == a3['start']['values']
    weights = [k for k in ADAPTIVE_STATE if k.startswith('theta_f')]  # D12's
    assert a1['start']['values']['Tc_hat'] == 0.0  # D7, D12 start from no friction
    assert all(a1['start']['values'][k] == 0.0 for k in weights)
    assert a3['reset'].startswith('adaptation reset to') and a2['reset'] is None
    # The carried-over test starts where the first one ended (the idle loop between
    # them moves the estimates a little: its leakage and the residual error).
    start, end = a2['start']['values'], a1['end']['values']
    # D12's leakage pulls each weight towards their mean at fuzzy_friction_leakage 0.05/s:
    # over the idle seconds between the tests about a tenth of the way.
    assert [start[k] for k in weights] == pytest.approx([end[k] for k in weights], rel=0.15,
                                                        abs=0.05)
    assert max(end[k] for k in weights) > 1.0  # it learned the friction during the test
    assert all(a['end']['age_s'] is not None and a['end']['age_s'] >= 0.0 for a in (a1, a2, a3))
    # Learned friction and model: the carried-over test tracks better. The fresh ones
    # repeat within the lockstep loop's own spread (a set-point may reach the controller
    # a tick apart between runs: 0.018 N·m over three 2 s runs).
    spread = abs(ef3 - ef1)
    print(f'eF fresh {ef1:.3f}, carried over {ef2:.3f}, fresh {ef3:.3f} N·m')
    assert spread < 0.1 * ef1, (ef1, ef2, ef3)
    assert ef1 - ef2 > 3.0 * spread and ef1 - ef2 > 0.1, (ef1, ef2, ef3)
    assert bag_report([str(tmp_path / 'carried'), '--out', str(tmp_path / 'report')]) == 0
    out = (tmp_path / 'report' / 'report.md').read_text(encoding='utf8')
    assert '## Adaptive state: started carried over' in out and '| T̂c (N·m) |' in out
    assert '| adaptive state at the start | carried over |' in out


def test_a_realtime_test_starts_fresh_too_and_says_how_old_its_start_state_was(tmp_path):
    # The stand-in rig of test_loading_test.py: the no-real-time profile at 250 Hz.
    domain = str(next_domain())
    rate = ['-p', 'rate_hz:=250.0']
    procs = [subprocess.Popen(
        [sys.executable, '-m', module, '--ros-args', *args], env=clean_env(domain), cwd=ROOT,
        stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL) for module, args in (
            ('ptss_aftc.ros.controller_node', [
                '--params-file', str(ROOT / 'config' / 'aftc_controller_no_rt.yaml'), *rate,
                '-p', 'aftc.loop_delay:=1']),
            ('ptss_sim.ros.simulator_node', ['-p', 'lockstep:=false', *rate]))]
    try:
        proc = subprocess.run(
            [sys.executable, '-m', 'ptss_aftc.ros.loading_test', 'extra_torque', '--duration',
             '1.0', '--wait', '30', '--reset', '--bag', str(tmp_path / 'rt')],
            env=clean_env(domain), cwd=ROOT, capture_output=True, text=True, timeout=180.0)
    finally:
        stop(procs)
    assert proc.returncode in (0, 3), proc.stderr  # 3: a stall of this machine, INVALID
    assert 'reset_adaptation: adaptation reset to' in proc.stdout
    record = read_bag(tmp_path / 'rt').metadata['adaptive_state']
    assert record['start_mode'] == 'fresh' and record['start']['values']['Tc_hat'] == 0.0
    # Wall clock: the ticks at rest between the answer and the first set-point.
    assert 0.0 <= record['start']['age_s'] < 30.0
    if record['end']['age_s'] is not None:  # a /diagnostics came after the test
        assert set(record['end']['values']) == set(ADAPTIVE_STATE)
