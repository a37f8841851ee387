"""Property-based tests (hypothesis) of the ROS-free core under arbitrary input.

Every controller on the step interface (AFTC default and paper presets, PID, fuzzy,
open loop, ADRC, DOB), fed random sequences of samples, finite (up to ±1e300) and non-finite:

* a non-finite input raises ControllerInputError (the core's documented behaviour;
  the node validates before and gives 0 V) and changes nothing;
* every returned voltage is finite and within ±voltage_limit, whatever came before;
* for inputs inside the rig's ranges, the adaptive estimates stay finite and inside
  [0, lambda_max].

And the plant: for any sequence of voltages (clipped by the DA card) and bounded
actuator commands, every measurement is finite.
"""
from __future__ import annotations

import math

from hypothesis import HealthCheck, given, settings, strategies as st
import pytest

from ptss_aftc.control.aftc_gains import PRESETS
from ptss_aftc.control.control_input import ControlInput, ControllerInputError
from ptss_aftc.control.registry import make_controller
from ptss_sim.actuator import Actuator
from ptss_sim.plant import ElsPlant

LIMIT = 10.0  # V
DT = 1.0 / 2000.0
CONTROLLERS = [('aftc', 'default'), ('aftc', 'paper'), ('pid', None), ('fuzzy', None),
               ('open_loop', None), ('adrc', None), ('dob', None)]

extreme = st.floats(allow_nan=False, allow_infinity=False, min_value=-1e300, max_value=1e300)
any_float = st.one_of(extreme, st.sampled_from([math.nan, math.inf, -math.inf]))
samples = st.tuples(any_float, any_float, any_float, any_float, any_float)
# The rig's ranges: the torque sensor (±300 N·m), a few turns, the motor's speed range.
torque = st.floats(-300.0, 300.0)
rig_samples = st.tuples(torque, st.floats(-20.0, 20.0), st.floats(-100.0, 100.0),
                        st.floats(-1.0, 1.0), st.floats(-250.0, 250.0))


def _make(name: str, preset: str | None):
    return make_controller(name, preset, voltage_limit=LIMIT)


@pytest.mark.parametrize('name, preset', CONTROLLERS)
@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(seq=st.lists(samples, min_size=1, max_size=40))
def test_output_is_finite_and_within_the_limit_or_the_input_is_refused(name, preset, seq):
    ctl = _make(name, preset)
    for values in seq:
        inp = ControlInput(*values)
        if all(math.isfinite(v) for v in values):
            u = ctl.step(inp, DT)
            assert math.isfinite(u) and abs(u) <= LIMIT, (values, u)
        else:
            before = ctl.internals()
            with pytest.raises(ControllerInputError):
                ctl.step(inp, DT)
            assert ctl.internals().keys() == before.keys()
            assert all(a == b or (math.isnan(a) and math.isnan(b))
                       for a, b in zip(ctl.internals().values(), before.values()))


@pytest.mark.parametrize('preset', ['default', 'paper'])
@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(seq=st.lists(rig_samples, min_size=1, max_size=200))
def test_adaptive_estimates_stay_finite_and_projected_for_inputs_in_the_rigs_ranges(preset, seq):
    ctl = make_controller('aftc', preset, voltage_limit=LIMIT)
    lam_max = PRESETS[preset].lambda_max
    for values in seq:
        u = ctl.step(ControlInput(*values), DT)
        assert math.isfinite(u) and abs(u) <= LIMIT
        internals = ctl.internals()
        for key in ('lambda1_hat', 'lambda2_hat'):
            assert math.isfinite(internals[key]) and 0.0 <= internals[key] <= lam_max, internals
        assert all(math.isfinite(v) for v in internals.values()), internals


@pytest.mark.parametrize('bad', ['torque', 'theta_m', 'omega_m', 'theta_d', 'xd'])
def test_each_non_finite_field_is_named_in_the_refusal(bad):
    ctl = _make('aftc', 'default')
    values = dict(torque=1.0, theta_m=0.0, omega_m=0.0, theta_d=0.0, xd=0.0)
    for v in (math.nan, math.inf, -math.inf):
        with pytest.raises(ControllerInputError, match=bad):
            ctl.step(ControlInput(**{**values, bad: v}), DT)


@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(volts=st.lists(st.one_of(st.floats(-LIMIT, LIMIT), extreme), min_size=1, max_size=30),
       theta_d=st.floats(-0.5, 0.5), fixed=st.booleans())
def test_plant_measurements_are_finite_for_any_voltage(volts, theta_d, fixed):
    plant = ElsPlant(actuator=Actuator.shaft_fixed() if fixed else Actuator.fifth_order())
    for u in volts:
        # Each voltage held 10 periods: long enough for the motor to run into the shaft.
        for _ in range(10):
            m = plant.step(u, theta_d, DT)
        assert all(math.isfinite(v) for v in (m.torque, m.theta_m, m.omega_m, m.theta_a,
                                               m.omega_a, m.torque_true)), (u, m)
