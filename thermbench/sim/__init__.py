"""Simulated recordings: scenes, a thermal sensor model, and bags written from them.

Product code, not test code: users try the toolkit and make training data with it.
The names below are loaded on first use, so that ``thermbench.sim.names`` (what
``thermbench simulate --help`` shows) does not pay for rendering and bag writing.
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from thermbench.sim.record import SimOptions, SimSummary, simulate
    from thermbench.sim.scenarios import SCENARIOS

__all__ = ['SCENARIOS', 'SimOptions', 'SimSummary', 'simulate']

_HOME = {
    'SCENARIOS': 'scenarios',
    'SimOptions': 'record',
    'SimSummary': 'record',
    'simulate': 'record',
}


def __getattr__(name: str) -> Any:
    if name not in _HOME:
        msg = f'module {__name__!r} has no attribute {name!r}'
        raise AttributeError(msg)
    return getattr(importlib.import_module(f'{__name__}.{_HOME[name]}'), name)
