"""Evaluation: trajectory error (ATE, RPE, coverage) and depth error, with figures.

``formats`` reads trajectories (TUM, EuRoC, KITTI, bag topics); ``trajectory`` and
``depth`` compute; ``plots`` draws. None of them writes result files: the CLI does
(``thermbench ate``, ``thermbench depth-eval``).
"""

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
