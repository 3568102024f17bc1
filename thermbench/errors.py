"""The exceptions thermbench raises for conditions it knows about.

Every known condition is one of these, with a message that names the file or topic, says
what is wrong and what to do. The CLI prints the message as one line and exits with
``exit_code``; anything else is a bug and gets a traceback.
"""

from __future__ import annotations


class ThermbenchError(Exception):
    """A known failure at run time (exit code 1)."""

    exit_code = 1


class InputError(ThermbenchError):
    """Bad input or usage: a file, topic, option or value the user can fix (exit code 2)."""

    exit_code = 2


class BagError(InputError):
    """A bag that cannot be opened or read: missing, empty, truncated, corrupt or foreign."""
