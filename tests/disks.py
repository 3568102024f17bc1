"""Real small disks for the tests that a full or read-only output is one clear line.

A tmpfs mounted by root, filled to the last bytes or remounted read-only: the kernel's own
ENOSPC and EROFS, not a simulation of them. Where mounting is not allowed (not root, a
container without the capability) the test is skipped, saying why.
"""

from __future__ import annotations

import os
import subprocess
from contextlib import contextmanager
from typing import TYPE_CHECKING

import pytest

if TYPE_CHECKING:
    from collections.abc import Iterator
    from pathlib import Path

#: The file ``fill`` writes; a test checks it is all that is left on the disk.
FILLER = 'filler'


def _mount(args: list[str], what: str) -> None:
    if os.geteuid() != 0:
        pytest.skip(f'{what} needs root')
    done = subprocess.run(['mount', *args], capture_output=True, check=False)
    if done.returncode != 0:
        pytest.skip(f'cannot {what} here: {done.stderr.decode().strip()}')


@contextmanager
def tmpfs(folder: Path, *, size: str = '5m', read_only: bool = False) -> Iterator[Path]:
    """``folder`` (created) as a tmpfs of ``size``, unmounted afterwards."""
    folder.mkdir(parents=True, exist_ok=True)
    options = f'size={size}' + (',ro' if read_only else '')
    _mount(['-t', 'tmpfs', '-o', options, 'tmpfs', str(folder)], 'mount a tmpfs')
    try:
        yield folder
    finally:
        subprocess.run(['umount', '-l', str(folder)], check=False)


def remount_read_only(disk: Path) -> None:
    """Make a mounted ``tmpfs`` read-only from now on."""
    _mount(['-o', 'remount,ro', str(disk)], 'remount a tmpfs read-only')


def fill(disk: Path, *, leave: int = 0) -> None:
    """Fill ``disk`` until ``leave`` bytes are free (0: until writing fails)."""
    with (disk / FILLER).open('ab') as f:
        try:
            while (free := os.statvfs(disk).f_bavail * os.statvfs(disk).f_frsize) > leave:
                f.write(bytes(min(65536, max(free - leave, 4096))))
                f.flush()
        except OSError:
            pass  # full
