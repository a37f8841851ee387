"""The supervisor's protocols: the configuration and the controllers the package builds
satisfy them (the attributes and methods the supervisor reads exist)."""
from __future__ import annotations

import typing

from ptss_aftc.control.loop_types import Core, LoopConfig
from ptss_aftc.params.controller_params import ControllerConfig


def test_the_controller_config_has_every_attribute_the_supervisor_reads():
    config = ControllerConfig.from_values({})
    for name in typing.get_type_hints(LoopConfig):
        assert hasattr(config, name), name


def test_every_registered_controller_has_the_core_methods():
    from ptss_aftc.control.registry import controller_names

    for controller in controller_names():
        core = ControllerConfig.from_values({'controller': controller}).build()
        for method in ('step', 'internals', 'reset'):
            assert callable(getattr(core, method)), (controller, method)
    assert {'step', 'internals', 'reset'} <= set(vars(Core))
