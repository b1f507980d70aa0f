"""Exceptions with messages meant for the user (the CLI prints them on one line, exit 2)."""


class BeamInferError(Exception):
    """Base class: a problem with the user's input, reported without a traceback."""


class ScenarioError(BeamInferError):
    """A scenario file is missing, malformed, has an unknown key or a bad value."""


class TODError(BeamInferError):
    """A TOD file is not one, is corrupt, has NaNs or lacks a variable."""


class OutputExistsError(BeamInferError):
    """An output exists and --force was not given."""


class WindowError(BeamInferError):
    """A window-function input or option is unusable."""


class EphemerisError(BeamInferError):
    """An ephemeris file (spacecraft or planet table, JPL kernel) is missing or unusable."""
