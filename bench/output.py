"""What the benchmarks share around their tables: the private DDS domain they run on,
the load average they report, and the Markdown report printed and written to a file."""
from __future__ import annotations

import os
from pathlib import Path
import random
import sys


def private_domain() -> None:
    """Run this process and its children on a random ROS_DOMAIN_ID in 200-230 with
    localhost-only discovery: nothing leaves the host or meets other tests."""
    os.environ['ROS_DOMAIN_ID'] = str(random.randint(200, 230))
    os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'


def load_average() -> str:
    """The 1, 5 and 15 min load averages, as ``a / b / c``."""
    return ' / '.join(f'{x:.2f}' for x in os.getloadavg())


def publish(text: str, path: Path) -> None:
    """Print the report ``text`` and write it to ``path`` (its directory created)."""
    print(text)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(text, encoding='utf-8')
    print(f'(written to {path})', file=sys.stderr)


def table_head(*columns: str) -> list[str]:
    """The header and separator lines of a Markdown table of ``columns``."""
    return ['| ' + ' | '.join(columns) + ' |', '|' + '---|' * len(columns)]
