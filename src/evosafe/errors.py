"""The errors of evosafe: the one a user can cause, and the two of training that hits NaN.

Anything raised as :class:`EvosafeError` is a mistake in the user's input (an unknown id, a bad
option, a wrongly shaped array).  The command line prints its message on one line and exits with
status 2; library callers get an ordinary ``ValueError`` subclass with a message naming what was
wrong and what would be right.
"""


class EvosafeError(ValueError):
    """A user-caused error; its message names the offending value and the accepted ones."""


class NonFinite(RuntimeError):
    """Observations, rewards, losses or weights stopped being finite numbers (inside an epoch)."""


class TrainingStopped(RuntimeError):
    """Training hit non-finite numbers; the message names the epoch and the last good checkpoint
    (the command line prints it and exits with status 1)."""
