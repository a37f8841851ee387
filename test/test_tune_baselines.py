"""The stated search behind the ADRC and DOB presets (ptss_sim.closed_loop.tune_baselines):
what counts as keeping control, the objective's scale, signals that are none of the
paper's tests, and the registered presets as feasible results of it."""
from __future__ import annotations

import math

import numpy as np
import pytest

from ptss_aftc.control.adrc import ADRC_PRESETS
from ptss_aftc.control.dob import DOB_PRESETS
from ptss_aftc.lab.bandwidth_bag import DEFAULT_FREQUENCIES
from ptss_aftc.loading.scenarios import get_scenario
from ptss_sim.closed_loop import tune_baselines as tb

T = np.arange(0, 3.0, 5e-4)


def test_a_steady_loop_keeps_control_and_a_growing_saturated_or_lost_one_does_not():
    steady = np.sin(2 * np.pi * 3 * T)
    growing = steady * np.exp(0.5 * T)
    volts = 0.1 * steady
    assert tb.keeps_control(T, steady, volts)
    assert not tb.keeps_control(T, growing, volts)
    railed = volts.copy()
    railed[:10] = 10.0  # 0.17 % of the samples on the rail
    assert not tb.keeps_control(T, steady, railed)
    assert not tb.keeps_control(T, np.where(T > 2.5, math.nan, steady), volts)
    assert not tb.keeps_control(T, 300.0 * steady, volts)


def test_the_tuning_signals_are_none_of_the_tests_they_are_judged_on():
    static, motion = tb.TUNING_SCENARIOS['static'], tb.TUNING_SCENARIOS['motion']
    assert static.fixed_shaft and not motion.fixed_shaft
    test_freqs = {1.0, 6.0, 4.0, 2.0, *DEFAULT_FREQUENCIES}
    assert not set(static.reference.frequencies) & test_freqs
    assert not set(motion.theta_d_signal.frequencies) & test_freqs
    for name in ('static_1hz', 'static_6hz', 'extra_torque', 'gradient'):
        assert get_scenario(name).description not in (static.description, motion.description)


def test_the_checks_are_the_aftc_margins():
    delays = {c.delay for c in tb.CHECKS}
    assert delays == {0, tb.DESIGN_DELAY + 1, tb.DESIGN_DELAY}
    gain = [c for c in tb.CHECKS if c.Km_factor != 1.0]
    assert len(gain) == 1 and 20 * math.log10(gain[0].Km_factor) == pytest.approx(10.0)


def test_no_control_scores_1_on_each_signal():
    # Open loop: on the fixed shaft Tl = 0, e = -xd; the motion run is its own reference.
    assert tb.objective('open_loop', None) == pytest.approx(2.0, rel=1e-9)


def test_the_moves_of_the_coordinate_search():
    adrc, dob = tb.SEARCHES['adrc'].moves, tb.SEARCHES['dob'].moves
    assert adrc['omega_o'](1000.0) == tuple(1000.0 * s for s in tb.STEPS)
    assert adrc['loop_delay'](0) == (1,) and adrc['loop_delay'](tb.DESIGN_DELAY + 1) == (
        tb.DESIGN_DELAY,)
    assert dob['kd'](0.0) == (1e-5,) and dob['ki'](2.0)[-1] == 0.0


@pytest.mark.slow
@pytest.mark.parametrize('law, gains', [('adrc', ADRC_PRESETS['default']),
                                        ('dob', DOB_PRESETS['default'])])
def test_the_registered_presets_keep_control_in_every_check_and_beat_the_start(law, gains):
    assert tb.feasible(law, gains) == ''
    assert tb.objective(law, gains) < tb.objective(law, tb.SEARCHES[law].start)
