"""The controller contract (ptss_aftc.control.contract): what a control law must offer to
be run by the batch runner and the node, and the loop settings it is built for."""
from __future__ import annotations

import pytest

from ptss_aftc.control.aftc_gains import NominalModel
from ptss_aftc.control.contract import Controller, LoopSettings

MEMBERS = dict(name='law', voltage_limit=10.0, step=lambda self, inp, dt: 0.0,
               reset=lambda self: None, internals=lambda self: {},
               retune=lambda self, gains, settings: None)


def law(missing: str = '') -> object:
    """An instance of a class with every member of the contract but ``missing``."""
    return type('Law', (), {k: v for k, v in MEMBERS.items() if k != missing})()


def test_a_law_with_every_member_is_a_controller():
    assert isinstance(law(), Controller)


@pytest.mark.parametrize('missing', ['name', 'voltage_limit', 'step', 'reset', 'internals',
                                     'retune'])
def test_a_law_missing_one_member_is_not_a_controller(missing):
    assert not isinstance(law(missing), Controller)


def test_loop_settings_default_to_the_rigs_2_khz_10_v_loop_on_the_identified_plant():
    s = LoopSettings()
    assert (s.rate_hz, s.voltage_limit, s.adapt) == (2000.0, 10.0, True)
    assert s.model == NominalModel()
