"""The loop delay applied off the tick path (ptss_aftc.control.delay_design): the box
designed in a child process equals the one designed in place, a new design reaches the
law only at the start of a tick, a stale one never, and an explicit delay stays."""
from __future__ import annotations

from dataclasses import replace
import time

import pytest

from ptss_aftc.control.aftc_gains import DEFAULT_GAINS, NominalModel
from ptss_aftc.control.delay_design import AutoLoopDelay, BoxDesign, DesignError
from ptss_aftc.control.loop_delay import WINDOW_REPORTS
from ptss_aftc.control.margins import design_bounds
from ptss_aftc.control.supervisor import Supervisor
from ptss_aftc.params.controller_params import ControllerConfig

M = NominalModel()


def in_place(delay: int, g=DEFAULT_GAINS):
    return design_bounds(delay, 2000.0, M.Km, M.Ks, M.Jm, M.Bm, g.k1, g.k2, g.gain_margin_db,
                         g.phase_margin_deg)


def wait(poll, seconds: float = 60.0):
    deadline = time.monotonic() + seconds
    while (out := poll()) is None and time.monotonic() < deadline:
        time.sleep(0.02)
    return out


@pytest.mark.ros  # a child process (conftest: ros starts processes)
def test_the_box_designed_in_a_child_process_is_the_one_designed_in_place():
    assert wait(BoxDesign(2, 2000.0, M, DEFAULT_GAINS).poll) == in_place(2)


@pytest.mark.ros  # a child process (conftest: ros starts processes)
def test_a_child_that_cannot_design_says_why():
    job = BoxDesign(20, 2000.0, M, replace(DEFAULT_GAINS, gain_margin_db=20.0,
                                           phase_margin_deg=80.0))
    with pytest.raises(DesignError, match='20 samples.*MarginError'):
        wait(job.poll)


def rig(values: dict, lockstep: bool):
    logs: list[str] = []
    auto = AutoLoopDelay(ControllerConfig.from_values(values), lockstep, logs.append)
    config = auto.configured(ControllerConfig.from_values(values))
    return auto, Supervisor(config, config.build(), 0.5), logs


def settle(auto, sup, p99: float) -> None:
    for _ in range(WINDOW_REPORTS):
        auto.report(sup, p99, 1000)


@pytest.mark.ros  # a child process (conftest: ros starts processes)
def test_in_real_time_the_new_box_is_designed_aside_and_swapped_in_at_a_tick():
    auto, sup, logs = rig({}, lockstep=False)
    core = sup.core
    assert core.loop_delay == 6 and core.bounds == in_place(6)  # conservative start
    settle(auto, sup, 0.4)
    assert auto.delay == 2 and auto.values(sup)['loop_delay_design'] == 'running'
    assert any('aftc.loop_delay 2 samples' in line for line in logs)
    wait(lambda: auto.report(sup, 0.4, 1000)
         or (None if auto.values(sup)['loop_delay_design'] == 'running' else True))
    assert core.loop_delay == 6  # designed, not yet in use: the swap waits for a tick
    sup.apply_retune()  # what the tick does first
    assert sup.core is core and core.loop_delay == 2 and core.bounds == in_place(2)
    auto.report(sup, 0.4, 1000)
    assert auto.values(sup)['loop_delay'] == '2' and 'in use' in logs[-1]


@pytest.mark.ros  # a child process (conftest: ros starts processes)
def test_a_design_for_gains_that_changed_meanwhile_is_dropped():
    auto, sup, _ = rig({}, lockstep=False)
    settle(auto, sup, 0.4)
    job = auto._job[0]
    new = auto.configured(ControllerConfig.from_values({'aftc.k2': 0.1}))
    sup.retune(new, lambda core, old, cfg: core.retune(cfg.gains['aftc'], cfg.settings) or core)
    sup.apply_retune()  # the parameter update designs its own box at the latency chosen
    assert sup.core.loop_delay == 2 and sup.core.gains.k2 == 0.1
    wait(job.poll)
    auto.report(sup, 0.4, 1000)
    sup.apply_retune()
    assert sup.core.gains.k2 == 0.1 and sup.core.bounds == in_place(2, sup.core.gains)


@pytest.mark.parametrize('values, lockstep, delay', [({'aftc.loop_delay': 3}, False, 3),
                                                     ({'aftc.loop_delay': 3}, True, 3),
                                                     ({}, True, 0)])
def test_explicit_or_lockstep_the_delay_is_fixed_and_reports_start_no_design(values, lockstep,
                                                                             delay):
    auto, sup, logs = rig(values, lockstep)
    settle(auto, sup, 4.0)
    v = auto.values(sup)
    assert sup.core.loop_delay == delay and v['loop_delay'] == str(delay)
    assert v['loop_delay_design'] == 'idle' and v['loop_delay_reason'] in logs[0]


def test_activation_on_another_clock_chooses_again_in_place():
    auto, sup, _ = rig({}, lockstep=False)
    auto.activate(sup, lockstep=True)
    assert sup.core.loop_delay == 0 and sup.config.latency == 0
    assert sup.core.bounds == in_place(0)
