"""ptss_sim.closed_loop.study_runs: plant conditions as factors on Table 1, the heating
ramp, a frozen AFTC holding its estimates, a stalled controller holding its voltage,
jobs equal to direct batch runs, and a process pool equal to the serial runs."""
from __future__ import annotations

from dataclasses import replace

import pytest

from ptss_aftc.control.aftc import AftcController
from ptss_aftc.control.aftc_gains import PRESETS
from ptss_aftc.loading.scenarios import get_scenario
from ptss_sim.batch import simulate
from ptss_sim.closed_loop.study_runs import NOMINAL, Condition, Job, Stalled, run_all, run_job


def test_condition_multiplies_table_1s_values_and_both_friction_torques():
    p = Condition('x', Jm=2.0, Bm=0.5, Km=0.8, Ks=1.1, friction=2.0, noise=0.3).params()
    assert p.Jm == pytest.approx(2.0 * 0.045) and p.Bm == pytest.approx(0.5 * 2.16)
    assert p.Km == pytest.approx(0.8 * 37.7) and p.Ks == pytest.approx(1.1 * 1964.7)
    assert p.friction.Tc == pytest.approx(2.0 * 3.3) and p.friction.Ts == pytest.approx(2.0 * 4.6)
    assert p.torque_noise_std == 0.3
    assert NOMINAL.params() == Condition('nominal').params() and NOMINAL.schedule() is None


def test_heating_ramp_goes_linearly_from_the_nominal_plant_to_its_end_factors():
    c = Condition('heating', ramp=(10.0, 20.0), ramp_Km=0.8, ramp_friction=1.5)
    at = c.schedule()
    assert at(0.0).Km == pytest.approx(37.7) and at(10.0).friction.Tc == pytest.approx(3.3)
    assert at(15.0).Km == pytest.approx(37.7 * 0.9) and at(15.0).friction.Ts == pytest.approx(4.6 * 1.25)
    assert at(20.0).Km == pytest.approx(37.7 * 0.8) and at(99.0).friction.Tc == pytest.approx(3.3 * 1.5)


def test_a_job_gives_the_numbers_of_the_same_direct_batch_run():
    g = replace(PRESETS['default'], loop_delay=1)
    cond = Condition('noise', Jm=1.2, noise=0.2)
    r = run_job(Job(g, 'extra_torque', 1.0, cond, delay=1, seed=3))
    direct = simulate(AftcController(g), get_scenario('extra_torque').with_duration(1.0),
                      plant_params=cond.params(), seed=3, delay_samples=1)
    assert (r['eF'], r['eM'], r['rms']) == (direct.metrics_true.eF, direct.metrics_true.eM,
                                            direct.metrics_true.rms)
    assert r['state']['Tc_hat'] == direct.internals['Tc_hat'][-1]


def test_a_frozen_aftc_holds_its_estimates_through_the_run():
    # The default's friction estimate is D12's weights (its Tc_hat internal their level).
    values = {'lambda1_hat': 0.4, 'lambda2_hat': 0.2, 'theta_f0': 2.0, 'theta_f2': 1.5}
    r = run_job(Job(PRESETS['default'], 'extra_torque', 0.6, frozen=tuple(sorted(values.items()))))
    for k, v in values.items():
        assert r['state'][k] == v
    adaptive = run_job(Job(PRESETS['default'], 'extra_torque', 0.6))
    assert adaptive['state']['theta_f1'] != 0.0  # the same run adapting moves them


@pytest.mark.slow  # two worker processes start, import the simulator and load its kernels
def test_a_process_pool_returns_the_serial_results_in_job_order():
    jobs = [Job(PRESETS['default'], 'extra_torque', 0.6, Condition(f'Jm {f}', Jm=f))
            for f in (0.7, 1.0, 1.3)]
    assert run_all(jobs, workers=2) == [run_job(j) for j in jobs]


def test_a_stalled_controller_holds_its_voltage_and_the_stall_raises_the_error():
    sc = get_scenario('extra_torque').with_duration(1.5)
    gains = PRESETS['default']
    first = 2000  # 1.0 s: θd crosses 0, the actuator at its fastest (0.8π rad/s)
    plain = simulate(AftcController(gains), sc, delay_samples=2)
    none = simulate(Stalled(AftcController(gains), first, 0), sc, delay_samples=2)
    assert (none.voltage == plain.voltage).all()   # a stall of 0 periods changes nothing
    stalled = simulate(Stalled(AftcController(gains), first, 4), sc, delay_samples=2)
    held = stalled.voltage[first + 2:first + 6]    # applied 2 samples late (the delay)
    assert (held == stalled.voltage[first + 1]).all()
    near = (plain.t >= 0.9) & (plain.t <= 1.5)  # run_job's gap_max window: -0.1 to +0.5 s
    e_plain = abs(plain.torque_true - plain.xd)[near].max()
    e_stall = abs(stalled.torque_true - stalled.xd)[near].max()
    # The stiff shaft (Ks ≈ 1965 N·m/rad) turns the angle the motor falls behind in
    # 2 ms of held voltage into newtons: at least 3× the error of the unstalled loop.
    assert e_stall > 3.0 * e_plain, (e_stall, e_plain)
    assert run_job(Job(gains, 'extra_torque', 1.5, delay=2, gap=(1.0, 4)))['gap_max'] == e_stall
