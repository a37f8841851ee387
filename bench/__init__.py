"""Benchmarks of the Python stack against the paper's 2 kHz (500 µs) loop: ``make bench``.

Not part of the installed package (setup.py packages only ptss_aftc and ptss_sim);
nothing in either imports this. Run from the repository root:
``python -m bench.run`` (see bench/run.py).
"""
