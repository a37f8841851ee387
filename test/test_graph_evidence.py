"""ptss_sim.ros.graph_evidence: a lockstep loading test through the ROS graph with the
simulator's voltage delay and sensor noise, judged on the simulator's true torque."""
import math

import pytest

from ptss_sim.ros.graph_evidence import CASES, main, run_case

pytestmark = [pytest.mark.ros, pytest.mark.slow]


def test_a_delayed_noisy_lockstep_run_is_measured_on_the_true_torque():
    r = run_case(2, 3, 1.0, 0.2)
    # 1 s (4 periods) of the extra-torque test: bounded, not saturated, and well below the
    # 12.4 N·m of the open loop even before the adaptation has settled.
    assert math.isfinite(r['eF']) and r['eF'] < 3.0 and r['saturated'] == 0.0


def test_cases_cover_every_delay_designed_for_and_one_sample_short():
    delays = {d for d, _ in CASES}
    assert delays == {0, 1, 2, 3, 4, 6}
    assert all((d, d) in CASES for d in delays)
    assert all((d, d - 1) in CASES for d in delays if d > 0)


def test_bad_case_list_is_refused_with_one_line(capsys):
    assert main(['--cases', 'x:y', '--duration', '1']) == 2
    assert 'DELAY:LOOP_DELAY' in capsys.readouterr().err
