"""The base of the errors a user causes and can mend: a bad file, configuration or argument.

The ``crunner`` commands print such an error as one line naming the problem (and the file or
key) and exit with status 2; any other exception is a bug and keeps its traceback.
"""


class InputError(ValueError):
    """Bad input: a missing or corrupt file, an invalid configuration, an impossible argument."""


class NotResetError(RuntimeError):
    """A closed loop ticked before its reset (which sets the controller's start state)."""
