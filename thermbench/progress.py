"""Progress bars that show on a terminal and stay silent when output is piped or logged."""

from __future__ import annotations

import sys
from typing import TYPE_CHECKING, TypeVar

from tqdm import tqdm

if TYPE_CHECKING:
    from collections.abc import Iterable, Iterator

T = TypeVar('T')


def progress(items: Iterable[T], *, total: int | None = None, desc: str = '') -> Iterator[T]:
    """Iterate ``items`` with a progress bar on stderr, only when stderr is a terminal."""
    bar = tqdm(
        items,
        total=total,
        desc=desc,
        unit='frame',
        leave=False,
        disable=not sys.stderr.isatty(),
        dynamic_ncols=True,
    )
    yield from bar
