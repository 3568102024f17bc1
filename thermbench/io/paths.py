"""Where outputs may go, and how one file is written so that no reader sees half of it.

Every command that writes (``convert``, ``run-slam``, ``run``, ``simulate``, ``train``)
removes or replaces its output when asked (``--force``) or writes into it. If that output
were the input recording, or a folder holding it, the user's data would be gone.
``check_output_apart`` is the one check they all call before doing any work.

``write_atomic`` is the one way a single result file (JSON, CSV, a report, a figure, a
vocabulary, a baseline) is written: into a temporary file beside it, then renamed over
it, so the file under its final name is either the old one or the complete new one.

``refuse_existing`` is the one way a command refuses to replace what is there: one line
naming the path and ``--force`` (exit 2). Which outputs a command guards, and when it
checks them (before any work), is the command's own rule.

Deliberately not here: directories (``SequenceWriter`` and ``run-slam`` publish theirs by
renaming).
"""

from __future__ import annotations

import contextlib
import os
from pathlib import Path
from typing import TYPE_CHECKING

from thermbench.errors import InputError

if TYPE_CHECKING:
    from collections.abc import Callable, Iterable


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


def refuse_existing(paths: Iterable[Path], *, force: bool) -> None:
    """Refuse, unless ``force``, to replace any of ``paths`` that exists.

    Raises:
        InputError: ``PATH exists; pass --force to replace it`` for the first that exists
            (a dangling link counts: replacing it would replace what it names), with how
            many more of them do.

    """
    if force:
        return
    there = [p for p in paths if p.exists() or p.is_symlink()]
    if there:
        more = f' (and {len(there) - 1} more of its outputs)' if len(there) > 1 else ''
        msg = f'{there[0]} exists{more}; pass --force to replace it'
        raise InputError(msg)


def write_atomic(
    path: Path,
    data: str | bytes,
    *,
    encoding: str = 'utf-8',
    check: Callable[[Path], object] | None = None,
) -> None:
    """Write ``data`` (text or bytes) to ``path`` through ``.NAME.tmp`` in the same folder.

    The temporary file is renamed over ``path`` (atomic on one file system, as
    ``os.replace``) only when it is complete and, if given, ``check(tmp)`` returned: a
    check that raises keeps the previous file. The temporary file never outlives the call.
    The folder must exist; the new file gets the permissions any new file gets (umask).

    Raises:
        OSError: The write or the rename failed (a full disk, a read-only folder); the
            caller says what the file was for.

    """
    path = Path(path)
    tmp = path.with_name(f'.{path.name}.tmp')
    try:
        if isinstance(data, bytes):
            tmp.write_bytes(data)
        else:
            tmp.write_text(data, encoding=encoding)
        if check is not None:
            check(tmp)
        tmp.replace(path)
    finally:
        # On a read-only file system even this fails; the original error is the one to see.
        with contextlib.suppress(OSError):
            tmp.unlink(missing_ok=True)
