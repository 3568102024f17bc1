"""thermbench: thermal and RGB-D robot recordings to SLAM results people can trust.

The package is layered (DESIGN.md section 3): ``io``, ``sync``, ``thermal`` and ``depth`` at
the bottom, then ``slam``, ``evaluation``, ``sim`` and ``train``, then ``convert``,
``pipeline`` and ``regress``, with the ``cli`` on top. Lower layers never import higher ones.
"""

from __future__ import annotations

from importlib.metadata import PackageNotFoundError, version

try:
    __version__ = version('thermbench')
except PackageNotFoundError:  # pragma: no cover - running from a source tree
    __version__ = '0.0.0+unknown'

__all__ = ['__version__']
