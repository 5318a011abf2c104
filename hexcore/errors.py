"""Typed errors. The CLI turns any HexftcError into a one-line message and exit status 2."""


class HexftcError(Exception):
    """Base class for errors a user can fix (bad input, impossible parameters)."""


class AirframeError(HexftcError, ValueError):
    """An airframe file is missing, malformed, or physically impossible."""


class ConfigError(HexftcError, ValueError):
    """A command-line option or configuration value is invalid."""
