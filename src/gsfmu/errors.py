"""The package's exceptions have one base, so a caller can catch whatever gsfmu raises on
purpose with ``except GsfmuError``."""


class GsfmuError(Exception):
    """Base of every exception gsfmu raises on purpose (bad input, failed run, ...)."""
