"""Exceptions that carry a one-line message meant for the user, not a traceback."""


class UsageError(Exception):
    """Bad input from the user (a file, a flag, a scenario): printed as one line, exit 2."""


class TrialFormatError(UsageError):
    """A trial log that does not follow tipdrake-trial/1; the message names file, row, column."""


class Terminated(KeyboardInterrupt):
    """SIGTERM, raised in the main thread: a `kill PID` unwinds like Ctrl-C, so `finally`
    blocks stop what the command started (a campaign's worker processes, the robot's
    command) instead of the process vanishing mid-write. Exit 143."""
