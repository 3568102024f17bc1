"""Where outputs may go: never onto, over or inside what a command reads.

Every command that writes (``convert``, ``run-slam``, ``run``, ``simulate``, ``train``)
removes or replaces its output when asked (``--force``) or writes into it. If that output
were the input recording, or a folder holding it, the user's data would be gone. This is
the one check they all call before doing any work.

Deliberately not here: whether an output exists (``--force`` is each writer's own rule).
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import TYPE_CHECKING

from thermbench.errors import InputError

if TYPE_CHECKING:
    from collections.abc import Iterable


def _real(path: Path) -> Path:
    # Links resolved, so that `out -> bag.mcap` is seen for what it is; a path that does
    # not exist yet resolves as far as it does.
    return Path(os.path.realpath(path))


def _bag_root(path: Path) -> Path:
    """A ROS2 bag's directory when ``path`` is one of its storage files, else ``path``."""
    parent = path.parent
    if path.suffix in {'.db3', '.mcap'} and (parent / 'metadata.yaml').is_file():
        return parent
    return path


def check_output_apart(output: Path, inputs: Iterable[Path], *, what: str = 'the output') -> None:
    """Refuse an ``output`` that is, contains or lies inside any of ``inputs``.

    Args:
        output: The file or directory a command will write (or replace).
        inputs: What the command reads (bags, sequences, files).
        what: How the message names the output (``'OUT'``, ``'--out'``...).

    Raises:
        InputError: ``output`` overlaps an input; the message names both.

    """
    out = _real(output)
    for given in inputs:
        src = _real(_bag_root(_real(given)))
        if out == src:
            how = 'is'
        elif src.is_relative_to(out):
            how = 'contains'
        elif out.is_relative_to(src):
            how = 'lies inside'
        else:
            continue
        msg = (
            f'{what} {output} {how} the input {given}: writing there could destroy the input; '
            'choose an output outside it'
        )
        raise InputError(msg)
