"""The package's exceptions have one base, so a caller can catch whatever gsfmu raises on
purpose with ``except GsfmuError``."""


class GsfmuError(Exception):
    """Base of every exception gsfmu raises on purpose (bad input, failed run, ...)."""


class InputError(GsfmuError):
    """The user's input cannot be worked on (a step, a file, a folder), found before the work
    starts: the command line ends with status 2."""
