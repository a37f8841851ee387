"""ptss_aftc.errors: every error class of both packages derives from PtssError, and the
commands print such an error as one line naming the command, never a traceback."""
from __future__ import annotations

import contextlib
import importlib
import inspect
import io
from pathlib import Path

import pytest

from ptss_aftc.errors import PtssError

ROOT = Path(__file__).resolve().parent.parent


def _module_names() -> list[str]:
    names = []
    for pkg in ('ptss_aftc', 'ptss_sim'):
        for p in sorted((ROOT / pkg).rglob('*.py')):
            parts = p.relative_to(ROOT).with_suffix('').parts
            names.append('.'.join(parts[:-1] if parts[-1] == '__init__' else parts))
    return names


def _error_classes() -> dict[str, type]:
    found = {}
    for name in _module_names():
        mod = importlib.import_module(name)
        for cls_name, cls in inspect.getmembers(mod, inspect.isclass):
            if cls.__module__ == name and issubclass(cls, BaseException):
                found[f'{name}.{cls_name}'] = cls
    return found


def test_every_exception_class_of_the_packages_derives_from_ptss_error():
    classes = _error_classes()
    # The walk reaches the packages' errors (a broken walk would pass vacuously).
    for known in ('ptss_sim.plant.PlantError', 'ptss_aftc.loading.scenarios.ScenarioError',
                  'ptss_aftc.loading.metrics.MetricsError', 'ptss_aftc.cli.CliError',
                  'ptss_sim.closed_loop.study_spec.StudyError'):
        assert known in classes
    bad = sorted(n for n, c in classes.items() if not issubclass(c, PtssError))
    assert not bad, f'not a PtssError: {bad}'


def test_ptss_error_is_an_exception_a_command_can_catch_and_not_a_system_exit():
    assert issubclass(PtssError, Exception)
    assert not issubclass(PtssError, (SystemExit, KeyboardInterrupt))


def _commands():
    from ptss_aftc.lab import identify_cli, margins_cli
    from ptss_aftc.loading import report
    from ptss_sim import batch
    from ptss_sim.closed_loop import robustness_study
    return {
        'bag_report: no bag': (report.main, ['/nonexistent/bag'], 'bag_report: error: no bag at'),
        'identify_actuator: no bag': (identify_cli.main, ['/nonexistent/bag'],
                                      'identify_actuator: error: no bag at'),
        'aftc_margins: negative gain': (margins_cli.main, ['--k1', '-1'],
                                        'aftc_margins: error: --k1 must be'),
        'paper_batch: run shorter than two periods': (batch.main, ['--duration', '0.1'],
                                                      'paper_batch: duration must be at least'),
        'robustness_study: no study file': (robustness_study.main, ['/nonexistent/study.yaml'],
                                            'robustness_study: /nonexistent/study.yaml: cannot read'),
    }


@pytest.mark.parametrize('case', sorted(_commands()))
def test_a_command_prints_a_ptss_error_as_one_line_and_fails(case):
    main, argv, start = _commands()[case]
    err, out = io.StringIO(), io.StringIO()
    with contextlib.redirect_stderr(err), contextlib.redirect_stdout(out):
        status = main(argv)
    text = err.getvalue()
    assert status != 0
    assert text.startswith(start) and text.count('\n') == 1, text
    assert 'Traceback' not in text + out.getvalue()
