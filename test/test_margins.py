"""Sampled-data margins of the frozen AFTC loop (ptss_aftc.control.margins) and the
``aftc_margins`` command.

The loop is rebuilt here without the module: the plant of Eq. (15)-(16) with θa = 0,
ẋ = [[0, 1], [-Ks/Jm, -Bm/Jm]] x + [0, Km/Jm] u, x = [θm, ωm], discretized for a
zero-order hold by its eigen-decomposition (Ad = V e^{ΛT} V⁻¹, Bd = A⁻¹(Ad - I)B);
the controller u[k] = -K2·(x2[k] + K1·Ks·θm[k]) + Ks·θm[k]/Km with x2 the encoder
difference (θm[k] - θm[k-1])/T, applied d samples later. Its stability is read from a
simulation and from the eigenvalues of the closed-loop state matrix.
"""
from __future__ import annotations


import numpy as np
import pytest

from ptss_aftc.control.aftc_gains import NominalModel
from ptss_aftc.control.margins import MarginError, design_bounds, loop_margins
from ptss_aftc.lab.margins_cli import main

RATE = 2000.0
T = 1.0 / RATE
M = NominalModel()
MODEL = (M.Km, M.Ks, M.Jm, M.Bm)


def zoh_plant(T: float) -> tuple[np.ndarray, np.ndarray]:
    a = np.array([[0.0, 1.0], [-M.Ks / M.Jm, -M.Bm / M.Jm]])
    b = np.array([0.0, M.Km / M.Jm])
    lam, v = np.linalg.eig(a)
    ad = (v @ np.diag(np.exp(lam * T)) @ np.linalg.inv(v)).real
    bd = np.linalg.solve(a, (ad - np.eye(2)) @ b)
    return ad, bd


AD, BD = zoh_plant(T)


def feedback_row(K1: float, K2: float) -> tuple[float, float]:
    """u[k] = c0·θm[k] + c1·θm[k-1]."""
    return -K2 / T - K2 * K1 * M.Ks + M.Ks / M.Km, K2 / T


def simulate(K1: float, K2: float, d: int, steps: int, theta0: float = 1e-3) -> np.ndarray:
    """|θm| of the loop from θm = theta0 at rest, for ``steps`` samples."""
    c0, c1 = feedback_row(K1, K2)
    x = np.array([theta0, 0.0])
    prev = theta0
    pending = [0.0] * d  # voltages computed, not yet applied (oldest first)
    out = np.empty(steps)
    for k in range(steps):
        theta = x[0]
        out[k] = abs(theta)
        u = c0 * theta + c1 * prev
        pending.append(u)
        x = AD @ x + BD * pending.pop(0)
        prev = theta
    return out


def closed_loop_radius(K1: float, K2: float, d: int) -> float:
    """Spectral radius of the closed loop, state [θm, ωm, θm[k-1], u[k-1], ..., u[k-d]]."""
    c0, c1 = feedback_row(K1, K2)
    n = 3 + d
    a = np.zeros((n, n))
    c = np.zeros(n)
    c[0], c[2] = c0, c1
    a[:2, :2] = AD
    if d == 0:
        a[:2, :] += np.outer(BD, c)
    else:
        a[:2, 3 + d - 1] = BD          # the voltage of d samples ago is applied
        a[3, :] = c                    # u[k] enters the delay line
        for i in range(1, d):
            a[3 + i, 3 + i - 1] = 1.0
    a[2, 0] = 1.0
    return float(np.max(np.abs(np.linalg.eigvals(a))))


@pytest.mark.parametrize('K1, K2, d', [(0.15, 0.3, 3), (0.3, 0.7, 3), (0.05, 0.15, 0),
                                       (0.33, 1.5, 0), (0.6, 1.5, 0), (0.15, 0.6, 6)])
def test_stability_agrees_with_a_simulation_of_the_sampled_loop(K1, K2, d):
    m = loop_margins(K1, K2, d, RATE, *MODEL)
    radius = closed_loop_radius(K1, K2, d)
    assert m.spectral_radius == pytest.approx(radius, rel=1e-6)
    steps = 4000  # 2 s
    theta = simulate(K1, K2, d, steps)
    tail = theta[-200:].max()
    if m.stable:
        assert tail < 1e-3 * theta[0]
    else:
        assert tail > 1e3 * theta[0]


def test_the_two_named_pairs_are_one_stable_one_unstable():
    assert loop_margins(0.15, 0.3, 3, RATE, *MODEL).stable
    assert not loop_margins(0.3, 0.7, 3, RATE, *MODEL).stable


@pytest.mark.parametrize('K1, K2, d', [(0.15, 0.3, 3), (0.1, 0.4, 1), (0.2, 0.2, 4),
                                       (0.33, 1.5, 0)])
def test_gain_margin_is_the_factor_on_k2_that_destabilizes(K1, K2, d):
    """C_fb = K2·(K1·Ks + (1 - z⁻¹)/T) scales with K2: g = 10^(GM/20) puts a closed-loop
    pole on the unit circle. The margins are read on a 3000-point frequency grid (2 rad/s
    apart), so allow 2 % either side."""
    m = loop_margins(K1, K2, d, RATE, *MODEL)
    assert m.stable and m.gain_margin_db > 0.0
    g = 10.0 ** (m.gain_margin_db / 20.0)
    assert closed_loop_radius(K1, 0.98 * g * K2, d) < 1.0
    assert closed_loop_radius(K1, 1.02 * g * K2, d) > 1.0
    # and stable all the way from 1 to the margin, not only near it
    for s in np.linspace(1.0, 0.98 * g, 12):
        assert closed_loop_radius(K1, s * K2, d) < 1.0


def test_box_shrinks_as_the_delay_grows_and_every_corner_meets_the_margins():
    gm, pm = 6.0, 30.0
    boxes = [design_bounds(d, RATE, *MODEL, 0.05, 0.15, gm, pm) for d in range(0, 7)]
    for b in boxes:
        for K1 in (b.k1, b.K1_max):
            for K2 in (b.k2, b.K2_max):
                corner = loop_margins(K1, K2, b.loop_delay, RATE, *MODEL)
                assert corner.stable
                assert corner.gain_margin_db >= gm and corner.phase_margin_deg >= pm
                assert closed_loop_radius(K1, K2, b.loop_delay) < 1.0
        assert b.worst.gain_margin_db >= gm and b.worst.phase_margin_deg >= pm
    for a, b in zip(boxes, boxes[1:]):
        dist_a = loop_margins(a.K1_max, a.K2_max, a.loop_delay, RATE, *MODEL).disturbance_gain
        dist_b = loop_margins(b.K1_max, b.K2_max, b.loop_delay, RATE, *MODEL).disturbance_gain
        assert (b.K1_max * b.K2_max <= a.K1_max * a.K2_max) or dist_b >= dist_a
        assert dist_b >= dist_a  # more delay never rejects the disturbance better


def test_design_bounds_refuses_a_negative_delay_and_impossible_margins():
    with pytest.raises(MarginError, match='loop_delay'):
        design_bounds(-1, RATE, *MODEL, 0.05, 0.15)
    with pytest.raises(MarginError, match='40 dB'):
        design_bounds(3, RATE, *MODEL, 0.05, 0.15, 40.0, 30.0)


def test_cli_prints_a_table_and_writes_a_png(tmp_path, capsys):
    png = tmp_path / 'margins.png'
    assert main(['--delay', '0', '3', '--plot', str(png)]) == 0
    out = capsys.readouterr().out
    rows = [line for line in out.splitlines() if line.startswith('| ') and line[2].isdigit()]
    assert [r.split('|')[1].strip() for r in rows] == ['0', '3']
    b3 = design_bounds(3, RATE, *MODEL, 0.05, 0.15)
    cells = [c.strip() for c in rows[1].split('|')[1:-1]]
    assert float(cells[3]) == b3.K1_max and float(cells[4]) == b3.K2_max
    assert png.read_bytes()[:8] == b'\x89PNG\r\n\x1a\n'


@pytest.mark.parametrize('argv, what', [
    (['--delay', '-1'], '--delay'),
    (['--rate', '0'], '--rate'),
    (['--rate', 'fast'], '--rate'),
    (['--delay', '3', '--gain-margin', '40'], 'no loop gains'),
])
def test_cli_bad_input_is_one_line_on_stderr_and_exit_2(argv, what, capsys):
    with pytest.raises(SystemExit) as exc:
        raise SystemExit(main(argv))
    assert exc.value.code == 2
    err = capsys.readouterr().err
    assert err.count('\n') == 1 and what in err
