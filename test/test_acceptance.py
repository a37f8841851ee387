"""ptss_sim.closed_loop.acceptance: the study, shortened (6 s of multi-sine, 1.5 s of
extra torque, two bandwidth tones), writes its report, figures and bag; its fits of
the simulated G5 agree with G5 where the paper's Ga does not, and the AFTC with the
true actuator model removes most of the extra torque."""
from __future__ import annotations

import re

import pytest

from ptss_aftc.loading.scenarios import get_scenario
from ptss_sim.closed_loop import acceptance

pytestmark = pytest.mark.slow  # its module fixture runs a whole acceptance study

SHORT = {'multisine': 6.0, 'extra_torque': 1.5}  # s: 2 s skipped + 2 periods; 6 periods


@pytest.fixture(scope='module')
def report(tmp_path_factory):
    out = tmp_path_factory.mktemp('acceptance')
    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(acceptance, 'get_scenario', lambda name: get_scenario(name).with_duration(SHORT[name]))
        mp.setattr(acceptance, 'DEFAULT_FREQUENCIES', (20.0, 50.0))
        mp.setattr(acceptance, 'DELAYS', (0, 3))
        mp.setattr(acceptance, 'FINE_STEP_HZ', 10.0)
        assert acceptance.main(['--out', str(out)]) == 0
    return out, (out / 'acceptance.md').read_text(encoding='utf8')


def _row(text: str, label: str) -> list[str]:
    line = next(ln for ln in text.splitlines() if ln.startswith(f'| {label} |'))
    return [c.strip() for c in line.strip('|').split('|')]


def _pct(cell: str) -> float:
    return float(re.match(r'([-\d.e+]+) %', cell).group(1))


def test_the_study_writes_its_report_figures_and_identification_bag(report):
    out, text = report
    for name in ('acceptance_identification.png', 'acceptance_bandwidth.png'):
        assert (out / name).stat().st_size > 10_000
    assert (out / 'acceptance_g5_multisine' / 'metadata.yaml').exists()
    assert text.startswith('# Lab acceptance on the simulator\n')
    for section in ('## 1. Identification', '## 2. Extra-torque', '## 3. Torque-loop bandwidth',
                    '## 4. Double-ten bandwidth against the loop delay', '## 5. Step test'):
        assert section in text


def test_g5s_own_structure_fits_it_and_the_papers_ga_does_not(report):
    _, text = report
    # Noise-free data: a fit with G5's structure matches exact G5 to a fraction of a
    # percent over 0-80 rad/s; Ga(s) (Eq. 71, another actuator) is tens of % off.
    exact_fit = _row(text, 'fit 5/2')[4]
    assert _pct(exact_fit.split('/')[0].strip()) < 0.5
    ga = _row(text, "paper's Ga, Eq. (71)")[4]
    assert _pct(ga.split('/')[0].strip()) > 10.0
    assert 'DC gains: G5 1.167' in text  # 2.8e16 / 2.4e16 = 7/6


def test_the_aftc_with_the_true_actuator_model_removes_most_of_the_extra_torque(report):
    _, text = report
    open_ef = float(_row(text, 'open loop (no controller)')[2])
    assert open_ef == pytest.approx(12.461, rel=0.1)  # Table 2, open loop
    true_g5 = _row(text, 'true G5')
    assert float(true_g5[2]) < open_ef
    assert _pct(true_g5[3]) > 80.0  # Table 2: the AFTC removes more than 80 %


def test_every_controller_gets_a_bandwidth_row(report):
    _, text = report
    for label in ('AFTC, model Ga (default)', 'AFTC, model true G5', 'PID (retuned)', 'fuzzy'):
        assert len(_row(text, label)) == 4


def test_the_aftc_steps_overshoot_at_most_5_percent_at_every_delay(report):
    # Issue 24's target for the smoothed square wave; the step table's rows are law,
    # then one "rise / overshoot / settling" cell per delay.
    _, text = report
    step = text[text.index('## 5. Step test'):]
    cells = _row(step, 'AFTC (default, loop_delay = delay)')[1:]
    assert len(cells) == 2
    for cell in cells:
        rise, overshoot, settling = (c.strip() for c in cell.split('/'))
        assert rise.endswith(' ms') and settling.endswith(' ms')
        assert _pct(overshoot) <= 5.0
    assert len(_row(step, 'PID tuned for the delay')) == 3
