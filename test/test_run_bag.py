"""ptss_sim.run_bag: a batch run written as a bag holds every sample, set-point and
voltage of the run, stamped and ordered as a lockstep loading_test recording (sample k
at τ_k = (k + 1) T, the next set-points at τ_k + T/4, the voltage at τ_k + T/2), with
the scenario in the self-description; an existing path is refused."""
from __future__ import annotations

import numpy as np
import pytest
from rosbags.highlevel import AnyReader

from ptss_aftc.interface import (ACTUATOR_COMMAND, ACTUATOR_JOINT_STATES, ELS_JOINT_STATES,
                                 MOTOR_VOLTAGE, TORQUE_REFERENCE)
from ptss_aftc.loading.bag_messages import BagError, jazzy_typestore
from ptss_aftc.loading.bag_reader import read_bag
from ptss_aftc.loading.scenarios import get_scenario
from ptss_sim.batch import RunResult
from ptss_sim.run_bag import write_run_bag

T_NS = 500_000  # the 2 kHz period, ns
N = 40


def _run() -> RunResult:
    """A run with recognisable series (not a simulation: the writer is under test)."""
    sc = get_scenario('gradient').with_duration(1.0)
    t = np.arange(N) * T_NS * 1e-9
    k = np.arange(N, dtype=float)
    return RunResult(sc, 'aftc', t, sc.xd(t), torque=1.0 + k, torque_true=2.0 + k,
                     voltage=-0.1 * k, theta_d=sc.theta_d(t), theta_a=0.001 * k)


@pytest.fixture(scope='module')
def bag(tmp_path_factory):
    path = tmp_path_factory.mktemp('run') / 'gradient'
    write_run_bag(_run(), path, parameters={'controller': 'aftc', 'k1': 2.5})
    return path


def test_every_sample_and_voltage_and_all_but_the_last_set_points_are_written(bag):
    data = read_bag(bag)
    tau = (np.arange(N) + 1) * T_NS
    els, act = data.topic(ELS_JOINT_STATES), data.topic(ACTUATOR_JOINT_STATES)
    np.testing.assert_array_equal(els.receive_ns, tau)
    np.testing.assert_array_equal(els.stamp_ns, tau)
    np.testing.assert_array_equal(els.fields['effort'], 1.0 + np.arange(N))
    np.testing.assert_array_equal(act.fields['position'], 0.001 * np.arange(N))
    np.testing.assert_array_equal(act.fields['effort'], 2.0 + np.arange(N))
    u = data.topic(MOTOR_VOLTAGE)
    np.testing.assert_array_equal(u.receive_ns, tau + T_NS // 2)
    np.testing.assert_array_equal(u.fields['data'], -0.1 * np.arange(N))
    # The driver publishes θd(s_k + T) and xd(s_k + T) after sample k; its last tick is
    # not recorded. Gradient loading: xd = 100 θd, θd = 0.2 sin(4π s).
    s_next = (np.arange(N - 1) + 1) * T_NS * 1e-9
    cmd, ref = data.topic(ACTUATOR_COMMAND), data.topic(TORQUE_REFERENCE)
    np.testing.assert_array_equal(cmd.receive_ns, tau[:-1] + T_NS // 4)
    np.testing.assert_allclose(cmd.fields['data'], 0.2 * np.sin(4 * np.pi * s_next), atol=1e-15)
    np.testing.assert_allclose(ref.fields['data'], 100 * 0.2 * np.sin(4 * np.pi * s_next), atol=1e-12)


def test_messages_are_in_the_lockstep_recording_order(bag):
    with AnyReader([bag], default_typestore=jazzy_typestore()) as reader:
        order = [(c.topic.lstrip('/'), t) for c, t, _ in reader.messages()
                 if not c.topic.endswith('metadata')]
    times = [t for _, t in order]
    assert times == sorted(times)
    at: dict[int, set[str]] = {}
    for topic, t in order:
        at.setdefault(t, set()).add(topic)
    for k in range(N):
        tau = (k + 1) * T_NS
        assert at[tau] == {ELS_JOINT_STATES, ACTUATOR_JOINT_STATES}
        assert at[tau + T_NS // 2] == {MOTOR_VOLTAGE}
        assert at.get(tau + T_NS // 4, set()) == (
            {ACTUATOR_COMMAND, TORQUE_REFERENCE} if k < N - 1 else set())
    assert len(at) == 3 * N - 1


def test_the_self_description_holds_the_scenario_and_the_parameters(bag):
    data = read_bag(bag)
    assert data.scenario['name'] == 'gradient'
    assert data.metadata['controller_parameters'] == {'controller': 'aftc', 'k1': 2.5}


def test_an_existing_path_is_refused(bag):
    with pytest.raises(BagError):
        write_run_bag(_run(), bag)
