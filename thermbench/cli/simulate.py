"""``thermbench simulate SCENARIO OUT``: render a recorded sequence and write it as a bag."""

from __future__ import annotations

import argparse
from typing import Any

def register(sub: Any) -> None:
    """Add the ``simulate`` subcommand."""
    p: argparse.ArgumentParser = sub.add_parser('simulate', help='render a synthetic recorded bag')
    p.set_defaults(run=run)


def run(args: argparse.Namespace) -> int:
    """Placeholder until the simulator lands."""
    return 0
