"""ptss_sim.calibrate: the open-loop extra torque grows with Coulomb friction, the
calibration keeps the Stribeck shape (Ts - Tc, ωs, ε), and the shipped Tc is the one
that gives Table 2's open-loop eF = 12.461 N·m."""
from __future__ import annotations

import re
from types import SimpleNamespace

import pytest

from ptss_sim import calibrate
from ptss_sim.plant import FrictionParams


def test_calibration_shifts_tc_and_ts_together_and_keeps_the_stribeck_velocities(monkeypatch):
    seen = []

    def fake_simulate(controller, scenario, plant_params):
        seen.append((controller.name, scenario.name, scenario.duration, plant_params.friction))
        return SimpleNamespace(metrics=SimpleNamespace(eF=1.0))
    monkeypatch.setattr(calibrate, 'simulate', fake_simulate)
    calibrate.open_loop_ef(5.0, duration=2.0)
    (name, scenario, duration, f), = seen
    base = FrictionParams()
    assert (name, scenario, duration) == ('open_loop', 'extra_torque', 2.0)
    assert f.Tc == 5.0 and f.Ts == pytest.approx(5.0 + base.Ts - base.Tc)
    assert (f.omega_s, f.epsilon) == (base.omega_s, base.epsilon)


def test_open_loop_extra_torque_grows_with_coulomb_friction():
    # With u = 0 the shaft drags the motor: more friction, more torque on the sensor.
    low, high = (calibrate.open_loop_ef(tc, duration=2.0) for tc in (2.0, 4.0))
    assert high - low > 2.0  # about 1.9 N·m of eF per N·m of Tc (and Ts): 3.8 here


def test_the_shipped_coulomb_friction_gives_table_2s_open_loop_extra_torque(capsys):
    assert calibrate.main(['--tc', '3.0', '3.6']) == 0
    out = capsys.readouterr().out
    rows = re.findall(r'^\| (\d+\.\d+) \| (\d+\.\d+) \|$', out, re.M)
    assert [float(r[0]) for r in rows] == [3.0, 3.6]
    tc_star = float(re.search(r'needs Tc = (\d+\.\d+) N·m', out).group(1))
    assert tc_star == pytest.approx(FrictionParams().Tc, abs=0.05)
