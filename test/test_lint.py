"""The code passes ruff with the repository's rules (ruff.toml): no unused or undefined
names, no import below code, no syntax error, in ptss_aftc, ptss_sim, bench and test;
no module reads another object's private attributes (outside test/)."""
from __future__ import annotations

from pathlib import Path
import subprocess
import sys

ROOT = Path(__file__).resolve().parent.parent
CHECKED = ('ptss_aftc', 'ptss_sim', 'bench', 'test')


def test_ruff_finds_nothing():
    # ruff is in requirements.txt: a missing ruff fails here rather than skipping the lint.
    out = subprocess.run([sys.executable, '-m', 'ruff', 'check', '--no-cache',
                          '--config', str(ROOT / 'ruff.toml'), '--output-format', 'concise',
                          *CHECKED], cwd=ROOT, capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stdout + out.stderr
