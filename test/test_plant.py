"""The ELS plant (Eq. 14-18) against physics."""
import math

import numpy as np
import pytest

from ptss_aftc.loading.metrics import tracking_metrics
from ptss_aftc.loading.scenarios import get_scenario
from ptss_sim.actuator import Actuator
from ptss_sim.plant import ElsPlant, PlantError, PlantParams

DT = 5e-4
IDEAL = dict(torque_bits=0, encoder_counts=0)


def test_open_loop_extra_torque_within_10_percent_of_paper():
    # Table 2, open loop: eF = 12.461 N·m (the friction is calibrated against it).
    sc = get_scenario('extra_torque')
    plant = ElsPlant(PlantParams(), Actuator.fifth_order())
    n = int(sc.duration / DT)
    t = np.arange(n) * DT
    tl = np.empty(n)
    for k in range(n):
        tl[k] = plant.measurement.torque
        plant.step(0.0, float(sc.theta_d(k * DT)), DT)
    ef = tracking_metrics(t, tl, sc.period).eF
    assert ef == pytest.approx(12.461, rel=0.10)


def test_constant_voltage_on_fixed_shaft_settles_at_km_times_u():
    # ωm → 0, smooth friction vanishes at rest: Km u = Tl at steady state (Eq. 14-16).
    plant = ElsPlant(PlantParams(**IDEAL), Actuator.shaft_fixed())
    for _ in range(4000):
        m = plant.step(1.0, 0.0, DT)
    assert m.torque == pytest.approx(37.7, rel=1e-3)
    assert abs(m.omega_m_true) < 1e-3


def test_negative_voltage_gives_negative_torque():
    plant = ElsPlant(PlantParams(**IDEAL), Actuator.shaft_fixed())
    for _ in range(400):
        m = plant.step(-2.0, 0.0, DT)
    assert m.torque < 0.0


def test_unforced_shaft_energy_never_increases():
    # With u = 0 and the shaft fixed the plant is passive: ½Jm ωm² + ½Ks θm² decays.
    p = PlantParams(**IDEAL)
    plant = ElsPlant(p, Actuator.shaft_fixed())
    plant.omega_m = 5.0
    energy = []
    for _ in range(2000):
        plant.step(0.0, 0.0, DT)
        energy.append(0.5 * p.Jm * plant.omega_m ** 2 + 0.5 * p.Ks * plant.theta_m ** 2)
    assert np.all(np.diff(energy) <= 1e-12)
    assert energy[-1] < 1e-3 * energy[0]


@pytest.mark.parametrize('omega', [-1.0, -0.005, 0.005, 0.01, 0.015, 0.2])
def test_steady_sliding_torque_follows_the_stribeck_law(omega):
    # The actuator drives the unpowered motor at a constant ω (θd a ramp over the 7/6 DC
    # gain of G5). At steady sliding Eq. (15) with ωm' = 0, u = 0 leaves
    # Tl = -(Bm ω + Tf(ω)), Tf(ω) = (Tc + (Ts - Tc) exp(-(ω/ωs)²)) tanh(ω/ε). Speeds where
    # the Stribeck slope beats Bm (stick-slip, 0.02-0.1 rad/s) have no steady state.
    p = PlantParams(**IDEAL)
    plant = ElsPlant(p, Actuator.fifth_order())
    for k in range(3000):
        m = plant.step(0.0, omega * 6.0 / 7.0 * (k + 1) * DT, DT)
    w, f = m.omega_m_true, p.friction
    tf = (f.Tc + (f.Ts - f.Tc) * math.exp(-(w / f.omega_s) ** 2)) * math.tanh(w / f.epsilon)
    assert w == pytest.approx(omega, rel=1e-3)
    # 1e-3 N·m: Jm ωm' left of the settled ramp is far below it; a 1 % error in any
    # friction constant moves Tl by more at one of these speeds.
    assert m.torque_true == pytest.approx(-(p.Bm * w + tf), abs=1e-3)


def test_voltage_beyond_the_card_range_is_clipped():
    a = ElsPlant(PlantParams(**IDEAL), Actuator.shaft_fixed())
    b = ElsPlant(PlantParams(**IDEAL), Actuator.shaft_fixed())
    for _ in range(100):
        ma = a.step(50.0, 0.0, DT)
        mb = b.step(10.0, 0.0, DT)
    assert ma.torque == mb.torque


@pytest.mark.parametrize('volts', [float('nan'), float('inf')])
def test_non_finite_voltage_is_rejected(volts):
    with pytest.raises(PlantError):
        ElsPlant().step(volts, 0.0, DT)


@pytest.mark.parametrize('dt', [0.0, -1e-3, float('nan')])
def test_bad_time_step_is_rejected(dt):
    with pytest.raises(PlantError):
        ElsPlant().step(0.0, 0.0, dt)


def test_noise_is_seeded_and_has_the_requested_spread():
    def readings(seed):
        plant = ElsPlant(PlantParams(torque_noise_std=0.2, torque_bits=0), Actuator.shaft_fixed(), seed=seed)
        return np.array([plant.step(0.0, 0.0, DT).torque for _ in range(4000)])
    a, b, c = readings(1), readings(1), readings(2)
    assert np.array_equal(a, b)
    assert not np.array_equal(a, c)
    assert np.std(a) == pytest.approx(0.2, rel=0.1)


def test_encoder_is_quantized_and_velocity_is_its_difference():
    p = PlantParams(encoder_counts=4096)
    plant = ElsPlant(p, Actuator.fifth_order())
    q = 2 * math.pi / 4096
    prev = plant.measurement.theta_m
    for k in range(400):
        m = plant.step(0.0, 0.1 * math.sin(8 * math.pi * k * DT), DT)
        assert m.theta_m / q == pytest.approx(round(m.theta_m / q), abs=1e-9)
        assert m.omega_m == pytest.approx((m.theta_m - prev) / DT)
        prev = m.theta_m


def test_a_packed_and_unpacked_plant_steps_on_as_the_original():
    # What loop_kernel relies on: pack() holds the whole state, unpack() puts it back.
    params = PlantParams(torque_noise_std=0.2, encoder_counts=4096)
    a, b = (ElsPlant(params, Actuator.fifth_order(), seed=3) for _ in range(2))
    for k in range(50):
        a.step(0.5, 0.05 * math.sin(0.1 * k), DT)
    state = a.pack()
    b.unpack(state)
    b.actuator.pack(DT, 21)  # discretized as a's: 10 RK4 sub-steps, 21 stage instants
    b.actuator.unpack(a.actuator.pack(DT, 21)[0])
    b.draw_noise(50)  # b's generator to where a's 50 steps left it
    assert b.measurement == a.measurement and np.array_equal(b.pack(), state)
    for k in range(20):
        assert a.step(-0.3, 0.01 * k, DT) == b.step(-0.3, 0.01 * k, DT)


def test_draw_noise_draws_what_the_steps_would():
    params = PlantParams(torque_noise_std=0.2, torque_bits=0)
    stepped, drawn = (ElsPlant(params, Actuator.shaft_fixed(), seed=5) for _ in range(2))
    readings = [stepped.step(0.0, 0.0, DT) for _ in range(10)]
    noise = drawn.draw_noise(10)
    # On a fixed shaft at rest the reading is the noise alone (Ks·(θm - θa) = 0 at u = 0).
    assert [m.torque - m.torque_true for m in readings] == pytest.approx(noise, abs=1e-12)
    assert ElsPlant(PlantParams(), seed=5).draw_noise(10).size == 0
