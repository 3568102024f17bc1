"""Simulated recordings: scenes, a thermal sensor model, and bags written from them.

Product code, not test code: users try the toolkit and make training data with it.
"""

from thermbench.sim.record import SimOptions, SimSummary, simulate
from thermbench.sim.scenarios import SCENARIOS

__all__ = ['SCENARIOS', 'SimOptions', 'SimSummary', 'simulate']
