"""What the command-line tools share."""
from __future__ import annotations

import argparse

from ptss_aftc.errors import PtssError


class OneLineParser(argparse.ArgumentParser):
    """An ArgumentParser whose usage errors are one line on stderr (exit status 2),
    without the usage block."""

    def error(self, message: str):
        self.exit(2, f'{self.prog}: error: {message} (see --help)\n')


class CliError(PtssError):
    """A bad input or option of a command-line tool; the message is one line."""
