"""AftcState (ptss_aftc.control.aftc_state): a live view of the controller's adaptive
state, read and written through the kernel's state array."""
from __future__ import annotations

from ptss_aftc.control import aftc_kernel
from ptss_aftc.control.aftc import AftcController
from ptss_aftc.control.aftc_gains import FRICTION_RULES_MAX


def test_a_slot_reads_and_writes_the_controllers_state_array():
    c = AftcController()
    s = c.kernel_arrays()[1]
    c.state.Jm_hat = 0.05
    assert s[aftc_kernel.S.Jm_hat] == 0.05
    s[aftc_kernel.S.lambda2_hat] = 3.5
    assert c.state.lambda2_hat == 3.5
    c.state.theta_f2 = 1.25
    assert c.state.friction_weights[2] == 1.25
    assert len(c.state.friction_weights) == FRICTION_RULES_MAX


def test_states_compare_by_value_and_reset_restores_the_start():
    a, b = AftcController(), AftcController()
    assert a.state == b.state
    a.state.Tc_hat = 2.0
    assert a.state != b.state and 'Tc_hat' in repr(a.state)
    a.reset()
    assert a.state == b.state
    assert set(a.state.as_dict()) == set(a.state.FIELDS) | {'internals'}
