"""Evaluation: trajectory error (ATE, RPE, coverage) and depth error, with figures.

``formats`` reads trajectories (TUM, EuRoC, KITTI, bag topics); ``trajectory`` and
``depth`` compute; ``plots`` draws; ``report`` formats results as text (Markdown tables,
the ``ate`` table, ATE JSON and CSV); ``choices`` names the formats, alignments and
defaults without importing evo (for ``thermbench ate --help``). None of them writes
result files: the CLI does (``thermbench ate``, ``thermbench depth-eval``). The names
below are loaded on first use.
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from thermbench.evaluation.formats import read_trajectory
    from thermbench.evaluation.trajectory import (
        AteResult,
        SessionAte,
        Trajectory,
        ate,
        ate_session,
        read_tum,
    )

__all__ = [
    'AteResult',
    'SessionAte',
    'Trajectory',
    'ate',
    'ate_session',
    'read_trajectory',
    'read_tum',
]

_HOME = dict.fromkeys(__all__, 'trajectory') | {'read_trajectory': 'formats'}


def __getattr__(name: str) -> Any:
    if name not in _HOME:
        msg = f'module {__name__!r} has no attribute {name!r}'
        raise AttributeError(msg)
    return getattr(importlib.import_module(f'{__name__}.{_HOME[name]}'), name)
