"""``thermbench inspect BAG``: what is in a bag, and which topics thermbench would use."""

from __future__ import annotations

import argparse
from typing import Any


def register(sub: Any) -> None:
    """Add the ``inspect`` subcommand."""
    p: argparse.ArgumentParser = sub.add_parser('inspect', help='summarise a bag')
    p.set_defaults(run=run)


def run(args: argparse.Namespace) -> int:
    """Placeholder."""
    return 0
