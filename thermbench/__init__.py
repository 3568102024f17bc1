"""thermbench: thermal and RGB-D robot recordings to SLAM results people can trust.

The package is layered (docs/architecture.md). Each row below is a layer, the top row
highest; a module imports only from its own package and from rows below its own, never
from a row above nor from a neighbour in its own row. ``tests/test_layers.py`` reads this
picture and checks every import in the package (module level and inside functions)
against it:

    __main__
    cli
    regress
    sweep
    pipeline
    train
    convert
    groundtruth
    evaluation
    slam  sim
    sync  thermal  depth
    io
    geometry  progress  memory
    errors  __init__

``__init__`` is this module (the version). ``train`` sits above ``convert`` on purpose:
its ``[data.simulate]`` renders bags with ``sim`` and converts them into training
sequences, as a user would before training. ``sweep`` sits above ``pipeline``: it runs
a pipeline's stages as Dask tasks, cell by cell (``regress`` may guard a sweep's
results). ``evaluation`` sits above ``slam`` and ``sim`` so that it may read what
``run-slam`` writes.
"""

from __future__ import annotations

#: The one place the version is written (pyproject.toml reads it from here): a literal, not
#: ``importlib.metadata.version``, whose import (email, zipfile, ...) would add ~35 ms to
#: every command's start.
__version__ = '0.1.0'

__all__ = ['__version__']
