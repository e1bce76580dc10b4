"""The project's exception hierarchy.

Setup paths raise these; the per-tick real-time path never raises, it returns a
:class:`hal.base.Status` instead.
"""


class RtctlError(Exception):
    """Root of every error rtctl raises on purpose."""


class ConfigError(RtctlError):
    """A configuration value is wrong. The message names the field, the value and what is allowed."""

    def __init__(self, field: str, value: object, allowed: str) -> None:
        self.field = field
        self.value = value
        self.allowed = allowed
        super().__init__(f"config field {field!r} = {value!r} is invalid: {allowed}")


class HalInitError(RtctlError):
    """A HAL backend could not be opened or configured."""


class HalOperationError(RtctlError):
    """A HAL backend failed outside the real-time path (enable, disable, close)."""


class HalTimeoutError(HalOperationError):
    """A HAL backend did not answer in time."""


class LogFormatError(RtctlError):
    """A file is not an rtctl MCAP log, is truncated beyond use, or has an unknown schema version."""
