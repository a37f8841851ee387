"""The AFTC law's named slots (ptss_aftc.control.aftc_layout): every gain has a slot of
p in its field order, the derived values after it, and no name is taken twice."""
from __future__ import annotations

from dataclasses import fields

from ptss_aftc.control import aftc_kernel, aftc_layout
from ptss_aftc.control.aftc_gains import FRICTION_RULES_MAX, MAX_LOOP_DELAY, AftcGains
from ptss_aftc.control.control_input import INTERNAL_LABELS


def test_the_parameters_are_the_gains_in_field_order_then_the_derived_values():
    names = tuple(f.name for f in fields(AftcGains))
    assert aftc_layout.PARAMS[:len(names)] == names
    assert aftc_layout.PARAMS[len(names):] == aftc_layout.DERIVED
    assert [getattr(aftc_layout.P, n) for n in aftc_layout.PARAMS] == list(
        range(len(aftc_layout.PARAMS)))


def test_each_layout_names_every_slot_once_and_the_kernel_uses_these():
    for names, slots in ((aftc_layout.PARAMS, aftc_layout.P), (aftc_layout.STATE, aftc_layout.S),
                         (aftc_layout.INTERNALS, aftc_layout.I)):
        assert len(set(names)) == len(names) == len(slots)
    assert aftc_layout.INTERNALS[:len(INTERNAL_LABELS)] == INTERNAL_LABELS
    assert aftc_kernel.S is aftc_layout.S and aftc_kernel.P is aftc_layout.P


def test_the_friction_state_holds_every_rule_and_the_longest_loop_delay():
    assert len(aftc_layout.FRICTION_WEIGHTS) == FRICTION_RULES_MAX
    assert set(aftc_layout.FRICTION_WEIGHTS) <= set(aftc_layout.STATE)
    assert set(aftc_layout.FRICTION_WEIGHTS) <= set(aftc_layout.INTERNALS)
    # D12 learns from the regressor of loop_delay + 1 samples ago: the ring holds it.
    assert aftc_layout.HISTORY >= MAX_LOOP_DELAY + 2
    assert f'friction_pos{aftc_layout.HISTORY - 1}' in aftc_layout.STATE
