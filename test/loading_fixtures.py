"""Test helper: loading-test bags of known sinusoids (and of controller trips) for the
analysis, figures and report tests.

The expected figures follow from the signals written: with xd = A sin(ωt) and
Tl = R·A sin(ωt − φ), e1 = Tl − xd is a sinusoid of amplitude A·|R·e^{−jφ} − 1|, so
eF is that amplitude, the final RMS is that amplitude / √2, Tl/xd = R and the lag φ.

A bag is written once per process for each set of arguments (and directory name: the
storage files carry it) and copied to the path asked for after that: the same bytes, a
copy of its own for each test, without the 6000 samples' messages written again.
"""
from __future__ import annotations

import copy
import functools
import math
from pathlib import Path
import shutil
import tempfile

import numpy as np

from ptss_aftc.loading.bag_messages import (DIAGNOSTIC_ARRAY, FLOAT64, FLOAT64_MULTI_ARRAY,
                                            JOINT_STATE, float64_cdr, float64_multiarray_cdr,
                                            jazzy_typestore, joint_state_cdr, joint_state_msg)
from ptss_aftc.loading.bag_writer import BagRecorder

T0_NS = 1_700_000_000_000_000_000
DT = 5e-4  # s, 2 kHz
F, A = 2.0, 40.0  # Hz, N·m
SCENARIO = {'name': 'synthetic_2hz', 'period': 1 / F, 'frequency': F}


def error_amplitude(ratio: float, lag_deg: float, amplitude: float = A) -> float:
    """|R e^{-jφ} - 1| · A, N·m."""
    return amplitude * abs(ratio * np.exp(-1j * math.radians(lag_deg)) - 1.0)


_WRITTEN: dict[str, tuple[Path, object]] = {}
_STORE: list[tempfile.TemporaryDirectory] = []


def _written_once(write):
    """``write(path, **kw)`` that writes each (kw, path.name) once and copies it after."""
    @functools.wraps(write)
    def cached(path: Path, **kw):
        path = Path(path)
        key = f'{write.__name__} {path.name} {sorted(kw.items())!r}'
        if key not in _WRITTEN:
            if not _STORE:
                _STORE.append(tempfile.TemporaryDirectory(prefix='loading_fixtures-'))
            written = Path(_STORE[0].name) / str(len(_WRITTEN)) / path.name
            written.parent.mkdir()
            _WRITTEN[key] = (written, write(written, **kw))
        written, result = _WRITTEN[key]
        shutil.copytree(written, path)
        return path if isinstance(result, Path) else copy.deepcopy(result)
    return cached


@_written_once
def write_sine_test(path: Path, *, ratio: float = 0.9, lag_deg: float = 10.0,
                    amplitude: float = A, frequency: float = F, duration: float = 3.0,
                    scenario=SCENARIO, spike: tuple[float, float] | None = None,
                    jitter: float = 0.0, extras: bool = True, xd_every: int = 1,
                    topics: dict[str, str] | None = None,
                    window: tuple[float, float] | None = None) -> dict[str, np.ndarray]:
    """A loading test with xd = A sin(ωt), Tl = R A sin(ωt − φ) (+ a spike of
    (time, N·m) on one sample), the signals taken at header stamps jittered by up to
    ``jitter`` s, with a stored ``test_window`` of (start, end) s if given (loading_test
    stores one); returns what was written."""
    rng = np.random.default_rng(1)
    k = np.arange(int(round(duration / DT)) + 1)
    stamp = k * DT + rng.uniform(-jitter, jitter, k.size)
    w = 2 * math.pi * frequency
    xd = amplitude * np.sin(w * stamp)
    tl = ratio * amplitude * np.sin(w * stamp - math.radians(lag_deg))
    if spike is not None:
        tl[int(round(spike[0] / DT))] += spike[1]
    types = topics or {'els/joint_states': JOINT_STATE, 'load/torque_reference': FLOAT64}
    if extras and topics is None:
        types |= {'els/motor_voltage': FLOAT64, 'aftc/internal': FLOAT64_MULTI_ARRAY}
    with BagRecorder(path, scenario=scenario, parameters={'controller': 'aftc', 'k1': 0.25}
                     ) as bag:
        for topic, msgtype in types.items():
            bag.add_topic(topic, msgtype)
        for i in k:
            recv = T0_NS + int(i) * 500_000
            stamp_ns = T0_NS + int(round(stamp[i] * 1e9))
            bag.write_raw('els/joint_states', recv,
                          joint_state_cdr(stamp_ns, 'load_motor', 0.0, 0.0, tl[i]))
            if 'load/torque_reference' in types and i % xd_every == 0:
                bag.write_raw('load/torque_reference', recv, float64_cdr(xd[i]))
            if 'els/motor_voltage' in types:
                bag.write_raw('els/motor_voltage', recv, float64_cdr(0.01 * i))
            if 'aftc/internal' in types:
                bag.write_raw('aftc/internal', recv, float64_multiarray_cdr(
                    ['xd', 'lambda1_hat', 'lambda2_hat'], [xd[i], 1e-3 * i, 2e-3 * i]))
        if window is not None:
            bag.annotate('test_window', {'start_ns': T0_NS + int(window[0] * 1e9),
                                         'end_ns': T0_NS + int(window[1] * 1e9), 'clock': 'wall'})
    return {'stamp': stamp, 'xd': xd, 'tl': tl}


def controller_diagnostics(stamp_ns: int, cause: str, trips: int, tripped_ticks: int):
    """A /diagnostics message as the controller publishes it (the keys report reads)."""
    types = jazzy_typestore().types
    kv = types['diagnostic_msgs/msg/KeyValue']
    values = {'state': 'active', 'trip_cause': cause,
              'trip_detail': '' if cause == 'none' else f'{cause} detail',
              'trips': str(trips), 'tripped_ticks': str(tripped_ticks)}
    status = types['diagnostic_msgs/msg/DiagnosticStatus'](
        level=2 if cause != 'none' else 0, name='aftc_controller: torque loop',
        message='x', hardware_id='els', values=[kv(key=k, value=v) for k, v in values.items()])
    return types[DIAGNOSTIC_ARRAY](header=joint_state_msg(stamp_ns, 'x').header,
                                   status=[status])


TRIPS = ((1.2, 'torque_limit'), (2.4, 'command_timeout'))
"""The trip onsets (s, cause) in the bag of :func:`write_tripped_test`."""


@_written_once
def write_tripped_test(path: Path) -> Path:
    """A 3 s loading test at 2 kHz (xd a 2 Hz sine, Tl = 0.9 xd, header stamps =
    receive times) with the controller's /diagnostics at 2 Hz reporting the trips of
    :data:`TRIPS`."""
    # Statuses at 2 Hz: a torque_limit trip reported at 1.5 s after 600 tripped ticks
    # (so at 1.2 s), a reset, then a command_timeout reported at 2.5 s after 200 more
    # tripped ticks (2.4 s): onsets by a tripped status after an untripped one and by a
    # trip count that went up.
    statuses = [(0.5, 'none', 0, 0), (1.0, 'none', 0, 0), (1.5, 'torque_limit', 1, 600),
                (2.0, 'none', 1, 1600), (2.5, 'command_timeout', 2, 1800),
                (3.0, 'command_timeout', 2, 2800)]
    with BagRecorder(path, scenario=SCENARIO,
                     parameters={'controller': 'aftc', 'rate_hz': 2000}) as bag:
        for topic, msgtype in {'els/joint_states': JOINT_STATE, 'load/torque_reference': FLOAT64,
                               'els/motor_voltage': FLOAT64,
                               '/diagnostics': DIAGNOSTIC_ARRAY}.items():
            bag.add_topic(topic, msgtype)
        k = np.arange(int(round(3.0 / DT)) + 1)
        for i in k:
            ns = T0_NS + int(i) * 500_000
            xd = A * math.sin(2 * math.pi * F * i * DT)
            bag.write_raw('els/joint_states', ns, joint_state_cdr(ns, 'load_motor', 0.0, 0.0,
                                                                  0.9 * xd))
            bag.write_raw('load/torque_reference', ns, float64_cdr(xd))
            bag.write_raw('els/motor_voltage', ns, float64_cdr(1.0))
        for t, cause, trips, ticks in statuses:
            ns = T0_NS + int(round(t * 1e9))
            bag.write('/diagnostics', ns, controller_diagnostics(ns, cause, trips, ticks))
    return path
