"""The package's own error type: bad input gets one clear line naming what is wrong."""


class ToknetError(ValueError):
    """Invalid input (a ``ValueError``); its message is one line naming the culprit."""


class UnreachablePathError(ToknetError):
    """A desired path that leaves the robot's reach: refused before any run starts."""
