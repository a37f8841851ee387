"""Closed-loop runs without ROS: any controller × scenario, and the paper's tables.

The loop is the one the ROS graph runs (simulator_node + controller_node in lockstep),
with the same sample timing (see ``simulate``), so the two give the same numbers;
``delay_samples`` = d holds each voltage over [t_k+d, t_k+d+1) instead. Where numba is
installed an AFTC run goes through ``loop_kernel`` (the loop compiled whole), else
through this module's loop, which steps any controller: the same bits either way
(test_aftc_kernel.py's equality test; ``simulate``'s ``backend`` chooses).
``paper_batch --paper`` (``make paper-batch``) prints Table 2 beside the paper's numbers,
the static and gradient experiments, the adaptation ablation and the robustness checks.
"""
from __future__ import annotations

import argparse
from collections import deque
from dataclasses import dataclass, field
from typing import Callable, Mapping
import sys
import time

import numpy as np

from ptss_aftc import jit
from ptss_aftc.control.aftc import AftcController
from ptss_aftc.control.aftc_kernel import INTERNALS
from ptss_aftc.control.contract import Controller
from ptss_aftc.control.control_input import INTERNAL_LABELS, ControlInput
from ptss_aftc.control.registry import controller_names
from ptss_aftc.loading.metrics import TrackingMetrics, extra_torque_removed, tracking_metrics
from ptss_aftc.loading.scenarios import SCENARIOS, Scenario, get_scenario
from ptss_aftc.params.controller_params import ControllerConfig, preset_values
from ptss_aftc.params.spec import Value

from ptss_sim import loop_kernel
from ptss_sim.actuator import Actuator
from ptss_sim.plant import ElsPlant, PlantParams

__all__ = ['PAPER_TABLE2', 'RunResult', 'actuator_for', 'simulate', 'run',
           'paper_tables', 'main', 'emit']

# Table 2 of the paper (N·m).
PAPER_TABLE2: dict[str, tuple[float, float]] = {
    'open_loop': (22.256, 12.461), 'fuzzy': (8.615, 6.846), 'aftc': (3.076, 2.231)}


@dataclass
class RunResult:
    """Time series of one closed-loop run (arrays over samples) and its metrics."""

    scenario: Scenario
    controller: str
    t: np.ndarray
    xd: np.ndarray
    torque: np.ndarray        # measured Tl (N·m)
    torque_true: np.ndarray   # noise-free Tl (N·m)
    voltage: np.ndarray       # applied u (V)
    theta_d: np.ndarray
    theta_a: np.ndarray
    internals: dict[str, np.ndarray] = field(default_factory=dict)

    @property
    def error(self) -> np.ndarray:
        return self.torque - self.xd

    @property
    def metrics(self) -> TrackingMetrics:
        """eM, eF, RMS of the measured error, as on the rig."""
        return tracking_metrics(self.t, self.error, self.scenario.period)

    @property
    def metrics_true(self) -> TrackingMetrics:
        """The same of the noise-free torque (the simulator's ground truth)."""
        return tracking_metrics(self.t, self.torque_true - self.xd, self.scenario.period)


def actuator_for(scenario: Scenario) -> Actuator:
    """Fixed shaft for static loading, else the 5th-order actuator."""
    return Actuator.shaft_fixed() if scenario.fixed_shaft else Actuator.fifth_order()


def simulate(controller: Controller, scenario: Scenario, *, plant_params: PlantParams = PlantParams(),
             actuator: Actuator | None = None, seed: int | None = 0, rate_hz: float = 2000.0,
             delay_samples: int = 0, analytic_xd_dot: bool = False,
             schedule: Callable[[float], PlantParams] | None = None,
             internals: bool = True, backend: str = 'auto') -> RunResult:
    """Run ``controller`` on the plant over ``scenario``, one control period per sample.

    Sample timing is the lockstep ROS graph's (ptss_sim/ros/graph.py), so the two give
    the same numbers: tick k at s_k = k·T reads the sample taken at s_k with xd(s_k)
    and θd(s_k) (both 0 at k = 0, before the first set-point arrives); the plant then
    holds the tick's voltage and θd(s_k + T) over [s_k, s_k + T].

    Parameters
    ----------
    controller : Controller
        A law on the step interface (``ptss_aftc.control.contract``); reset first.
    scenario : Scenario
        θd(t) (rad), xd(t) (N·m), xd'(t) (N·m/s) and the duration (s).
    plant_params : PlantParams, optional
        The plant: Table 1, friction, sensor noise and quantization.
    actuator : Actuator or None, optional
        The actuation system; None: :func:`actuator_for` the scenario.
    seed : int or None, optional
        Seed of the plant's torque-noise generator (None: fresh entropy).
    rate_hz : float, optional
        Control rate (Hz, > 0): T = 1/rate_hz s, round(duration · rate_hz) samples.
    delay_samples : int, optional
        d >= 0: tick k's voltage is held over [s_(k+d), s_(k+d+1)) (0 V before); an AFTC
        on loop_delay 'auto' is designed for d, as a measurement would find (loop_delay.py).
    analytic_xd_dot : bool, optional
        Give the controller the scenario's xd' (N·m/s); by default it filters its own
        derivative, as when xd comes on a topic.
    schedule : callable or None, optional
        ``schedule(t)`` -> PlantParams for the step starting at t (s): a plant that
        changes during the run, e.g. a motor heating up (the loop then runs in Python).
    internals : bool, optional
        Record every channel the controller's ``internals()`` reports, per sample
        (INTERNAL_LABELS; for the AFTC also q1, Jm_hat, ...); False: none (a study's
        runs: less memory, the same numbers).
    backend : {'auto', 'compiled', 'python'}, optional
        The loop's: 'auto' compiles it whole where it can be (loop_kernel.refusal),
        'compiled' that or an error, 'python' steps it sample by sample (the controller's
        own backend runs its law). The same numbers either way.

    Returns
    -------
    RunResult
        Per sample: t (s), xd, measured and true torque (N·m), applied voltage (V), θd
        and θa (rad), the internals' channels; ``metrics``: eM, eF, RMS (N·m).

    Raises
    ------
    ValueError
        delay_samples < 0, rate_hz <= 0, an unknown backend, or 'compiled' for a loop
        that cannot be compiled (the message says why).
    """
    compiled = jit.backend(backend) == 'compiled'
    if delay_samples < 0 or not rate_hz > 0.0:
        raise ValueError(f'delay_samples must be >= 0 and rate_hz > 0, got {delay_samples}, '
                         f'{rate_hz}')
    dt = 1.0 / rate_hz
    n = int(round(scenario.duration * rate_hz))
    plant = ElsPlant(plant_params, actuator if actuator is not None else actuator_for(scenario),
                     seed=seed)
    if hasattr(controller, 'latency'):  # an AFTC (or a wrapper of one): 'auto' takes d
        controller.latency = delay_samples
    controller.reset()
    t = np.arange(n + 1) * dt
    theta_d = np.asarray(scenario.theta_d(t), dtype=float)
    xd = np.asarray(scenario.xd(t), dtype=float)
    xd_dot = np.asarray(scenario.xd_dot(t), dtype=float)
    theta_d[0] = xd[0] = xd_dot[0] = 0.0
    whole = None
    refusal = 'a plant schedule' if schedule is not None else loop_kernel.refusal(controller, dt)
    if backend == 'compiled' and refusal is not None:
        raise ValueError(f'the loop cannot be compiled: {refusal}')
    if compiled and refusal is None:  # the same loop compiled whole: the same numbers
        whole = loop_kernel.run(controller, plant, theta_d, xd,
                                xd_dot if analytic_xd_dot else None, delay_samples, dt,
                                internals)
    if whole is not None:
        (torque, torque_true, theta_a, voltage), rows = whole
        segments = [(0, INTERNALS)]
    else:
        torque, torque_true, theta_a, voltage, rows, segments = _stepped(
            controller, plant, theta_d, xd, xd_dot if analytic_xd_dot else None, delay_samples,
            dt, schedule, internals)
    channels: dict[str, np.ndarray] = {}
    if internals:
        channels = {key: np.zeros(n) for key in INTERNAL_LABELS}
        for (start, keys), stop in zip(segments, [s for s, _ in segments[1:]] + [n]):
            block = np.asarray(rows[start:stop], dtype=float).reshape(stop - start, len(keys))
            for j, key in enumerate(keys):  # beyond INTERNAL_LABELS: the AFTC's K1, Tc_hat...
                channels.setdefault(key, np.zeros(n))[start:stop] = block[:, j]
    # asarray: the compiled loop's rows are arrays already (the Python loop's are lists).
    out = {'torque': np.asarray(torque), 'torque_true': np.asarray(torque_true),
           'voltage': np.asarray(voltage), 'theta_a': np.asarray(theta_a)}
    return RunResult(scenario, getattr(controller, 'name', type(controller).__name__), t[:n],
                     xd[:n], out['torque'], out['torque_true'], out['voltage'], theta_d[:n],
                     out['theta_a'], channels)


def _stepped(controller: Controller, plant: ElsPlant, theta_d: np.ndarray, xd: np.ndarray,
             xd_dot: np.ndarray | None, delay_samples: int, dt: float,
             schedule: Callable[[float], PlantParams] | None, internals: bool = True):
    """simulate's loop in Python, a step of the controller and of the plant per sample:
    (torque, torque_true, theta_a, voltage, internals rows, [(first sample, channel names)]);
    without ``internals``, no rows are collected."""
    n = len(theta_d) - 1
    # Per sample into lists, into arrays once at the end: a numpy store per value and
    # channel cost more than the plant's step.
    torque, torque_true, voltage, theta_a = [], [], [], []
    rows: list[tuple] | np.ndarray = []            # internals() values, per sample
    segments: list[tuple[int, tuple[str, ...]]] = []  # (first sample, its channel names)
    names: tuple[str, ...] = ()
    queue: deque[float] = deque([0.0] * delay_samples)
    th_d, xd_l = theta_d.tolist(), xd.tolist()
    xd_dot_l = xd_dot.tolist() if xd_dot is not None else [None] * (n + 1)
    step, internals_of = controller.step, controller.internals if internals else None
    law_row = None
    if internals and type(controller) is AftcController:
        # Its internals, a row of INTERNALS, copied into one array: no dict per sample.
        law_row, internals_of = controller.kernel_arrays()[3][0], None
        rows = np.empty((n, len(INTERNALS)))
        segments.append((0, INTERNALS))
    meas = plant.measurement
    for k in range(n):
        queue.append(step(ControlInput(meas.torque, meas.theta_m, meas.omega_m, th_d[k], xd_l[k],
                                       xd_dot_l[k]), dt))
        u = queue.popleft()
        torque.append(meas.torque)
        torque_true.append(meas.torque_true)
        theta_a.append(meas.theta_a)
        voltage.append(u)
        if internals_of is not None:
            values = internals_of()
            if tuple(values) != names:  # the first sample, or a controller whose channels change
                names = tuple(values)
                segments.append((k, names))
            rows.append(tuple(values.values()))
        elif law_row is not None:
            rows[k] = law_row
        if schedule is not None:
            plant.p = schedule(k * dt)
        meas = plant.step(u, th_d[k + 1], dt)
    return torque, torque_true, theta_a, voltage, rows, segments


def run(controller: str | Mapping[str, Value], scenario: str, *, noise: float = 0.0,
        delay_samples: int = 0, duration: float | None = None, seed: int = 0) -> RunResult:
    """A run of :func:`simulate` from names, on the nominal plant at 2 kHz.

    Parameters
    ----------
    controller : str or mapping
        The controller node's parameters (e.g. ``{'controller': 'aftc', 'aftc.preset':
        'paper'}``; missing names take the table defaults); a name alone means
        ``{'controller': name}``.
    scenario : str
        A scenario's name (``ptss_aftc.loading.scenarios.SCENARIOS``).
    noise : float, optional
        Torque-sensor noise σ (N·m).
    delay_samples, seed : int, optional
        As :func:`simulate`'s.
    duration : float or None, optional
        Length of the run (s); None: the scenario's.

    Returns
    -------
    RunResult
        As :func:`simulate`.

    Raises
    ------
    ParameterError
        A bad parameter name or value.
    ScenarioError
        Unknown scenario.
    ValueError
        As :func:`simulate`.
    """
    params = {'controller': controller} if isinstance(controller, str) else controller
    sc = get_scenario(scenario)
    if duration is not None:
        sc = sc.with_duration(duration)
    return simulate(ControllerConfig.from_values(params).build(), sc,
                    plant_params=PlantParams(torque_noise_std=noise), seed=seed,
                    delay_samples=delay_samples)


def _fmt(x: float) -> str:
    return f'{x:.3f}' if np.isfinite(x) and abs(x) < 1e4 else 'diverged'


def _status(r: RunResult) -> str:
    return 'saturated' if np.mean(np.abs(r.voltage) >= 0.999 * 10.0) > 0.5 else 'ok'


def paper_tables(duration: float | None = None, progress=None) -> str:
    """Markdown: Table 2 beside the paper, static and gradient loading, ablation and
    robustness, all from fresh batch runs on the nominal plant."""
    def go(label, params, scenario, **kw):
        progress and progress(label)
        return run(params, scenario, duration=duration, **kw)

    lines = []
    rows = [('open loop', {'controller': 'open_loop'}), ('PID (retuned)', {'controller': 'pid'}),
            ('PID (paper gains)', {'controller': 'pid', **preset_values('paper', 'pid')}),
            ('fuzzy', {'controller': 'fuzzy'}), ('AFTC (default preset)', {'controller': 'aftc'}),
            ('AFTC (paper preset)', {'controller': 'aftc', 'aftc.preset': 'paper'}),
            ('ADRC (default preset)', {'controller': 'adrc'}), ('DOB (default preset)', {'controller': 'dob'})]
    et = {label: go(f'extra_torque {label}', params, 'extra_torque') for label, params in rows}
    e_open = et['open loop'].metrics.eF
    lines += ['### Table 2: extra torque, θd = 0.1 sin(8πt) rad, xd = 0 (N·m)', '',
              '| controller | eM | eF | removed (eF) | paper eM | paper eF | paper removed |',
              '|---|---|---|---|---|---|---|']
    paper_key = {'open loop': 'open_loop', 'fuzzy': 'fuzzy', 'AFTC (default preset)': 'aftc'}
    p_open = PAPER_TABLE2['open_loop'][1]
    for label, r in et.items():
        m = r.metrics
        rem = '—' if label == 'open loop' else f'{extra_torque_removed(e_open, m.eF):.1f} %'
        if _status(r) != 'ok':
            rem += ' (saturated)'
        pk = paper_key.get(label)
        if pk:
            pm, pf = PAPER_TABLE2[pk]
            prem = '—' if pk == 'open_loop' else f'{100 * (1 - pf / p_open):.0f} %'
            paper = f'{pm:.3f} | {pf:.3f} | {prem}'
        else:
            paper = '— | — | —'
        lines.append(f'| {label} | {_fmt(m.eM)} | {_fmt(m.eF)} | {rem} | {paper} |')

    lines += ['', '### Static and gradient loading (eM / eF, N·m; eF as % of the amplitude)', '',
              '| controller | static 80 N·m 1 Hz | static 40 N·m 6 Hz | gradient 100 N·m/rad, 2 Hz |',
              '|---|---|---|---|']
    amp = {'static_1hz': 80.0, 'static_6hz': 40.0, 'gradient': 20.0}
    for label, params in rows[1:]:
        cells = []
        for sc in ('static_1hz', 'static_6hz', 'gradient'):
            m = go(f'{sc} {label}', params, sc).metrics
            cells.append(f'{_fmt(m.eM)} / {_fmt(m.eF)} ({100 * m.eF / amp[sc]:.1f} %)'
                         if np.isfinite(m.eF) and m.eF < 1e4 else 'diverged')
        lines.append(f'| {label} | ' + ' | '.join(cells) + ' |')

    lines += ['', '### Ablation: AFTC default preset, adaptation on vs frozen (eF, N·m)', '',
              '| experiment | adaptive | D7 off (no friction estimate) | D8 off (model not adapted) '
              '| λ̂1, λ̂2 frozen | all frozen (λ10, λ20, T̂c = 0, nominal model) |',
              '|---|---|---|---|---|---|']
    variants = [('', {}), (' without D7', {'aftc.friction_rate': 0.0}),
                (' without D8', {'aftc.adapt_rate_Jm': 0.0, 'aftc.adapt_rate_Bm': 0.0,
                                 'aftc.adapt_rate_Km': 0.0}),
                (' λ frozen', {'aftc.Gamma1': 0.0, 'aftc.Gamma2': 0.0}),
                (' frozen', {'adapt': False})]
    for sc in ('extra_torque', 'static_1hz', 'static_6hz', 'gradient'):
        cells = [_fmt(go(f'ablation {sc}{label}', {'controller': 'aftc', **params}, sc).metrics.eF)
                 for label, params in variants]
        lines.append(f'| {sc} | ' + ' | '.join(cells) + ' |')

    lines += ['', '### Robustness of the default AFTC in the extra-torque experiment', '',
              '| condition | eF (N·m) | removed | eF of the noise-free torque |', '|---|---|---|---|']
    for label, kw in [('nominal', {}), ('one-sample delay', {'delay_samples': 1}),
                      ('0.2 N·m torque noise (σ)', {'noise': 0.2}),
                      ('delay + noise', {'delay_samples': 1, 'noise': 0.2}),
                      ('3 samples + noise', {'delay_samples': 3, 'noise': 0.2})]:
        r = go(f'robustness {label}', {'controller': 'aftc'}, 'extra_torque', **kw)
        lines.append(f'| {label} | {_fmt(r.metrics.eF)} | '
                     f'{extra_torque_removed(e_open, r.metrics.eF):.1f} % | {_fmt(r.metrics_true.eF)} |')
    return '\n'.join(lines) + '\n'


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        prog='paper_batch', description='Closed-loop runs of the ELS without ROS.')
    parser.add_argument('--paper', action='store_true', help="print the paper's tables")
    parser.add_argument('--controller', choices=controller_names(), default='aftc')
    parser.add_argument('--preset', default=None,
                        help="the controller's gain preset (AFTC: default | latency_tolerant | "
                        "paper; PID: retuned | paper; default: the first)")
    parser.add_argument('--scenario', choices=sorted(SCENARIOS), default='extra_torque')
    parser.add_argument('--duration', type=float, default=None, help='s (default: the scenario\'s)')
    parser.add_argument('--delay', type=int, default=0, help='computation delay, samples')
    parser.add_argument('--noise', type=float, default=0.0, help='torque noise σ, N·m')
    parser.add_argument('--output', help='also write the Markdown to this file')
    args = parser.parse_args(argv)
    t0 = time.perf_counter()
    try:
        if args.paper:
            text = paper_tables(args.duration, progress=lambda s: print(f'  running {s}', file=sys.stderr))
        else:
            params: dict[str, Value] = {'controller': args.controller}
            if args.preset is not None:
                params.update(preset_values(args.preset, args.controller))
            r = run(params, args.scenario, noise=args.noise, delay_samples=args.delay,
                    duration=args.duration)
            m = r.metrics
            label = args.controller + (f' ({args.preset})' if args.preset else '')
            sat = float(np.mean(np.abs(r.voltage) >= 0.999 * 10.0))
            text = ('| controller | scenario | eM | eF | RMS | saturated |\n'
                    '|---|---|---|---|---|---|\n'
                    f'| {label} | {args.scenario} | {_fmt(m.eM)} | {_fmt(m.eF)} | {_fmt(m.rms)} '
                    f'| {100 * sat:.1f} % |\n')
    except ValueError as exc:
        print(f'paper_batch: {exc}', file=sys.stderr)
        return 2
    emit(text, args.output, t0)
    return 0


def emit(text: str, output: str | None, t0: float) -> None:
    """A command's Markdown on stdout (and into ``output`` if given), its wall time
    since ``t0`` (time.perf_counter) on stderr."""
    print(text)
    print(f'({time.perf_counter() - t0:.1f} s wall)', file=sys.stderr)
    if output:
        with open(output, 'w', encoding='utf-8') as fh:
            fh.write(text)


if __name__ == '__main__':
    sys.exit(main())
