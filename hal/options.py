"""Checks for a backend's ``hal.*`` options (no I/O): a ConfigError names the option."""

from __future__ import annotations

import math
from typing import Any

from hal.errors import ConfigError


def check_int(out: dict[str, Any], key: str, lo: int, hi: int, what: str = "") -> None:
    """Raise ConfigError naming ``hal.<key>`` unless ``out[key]`` is an int in [lo, hi]."""
    v = out[key]
    if not (type(v) is int and lo <= v <= hi):
        raise ConfigError(f"hal.{key}", v, what or f"an integer {lo}..{hi}")


def check_float(out: dict[str, Any], key: str, lo: float, hi: float, unit: str = "s") -> None:
    """Raise ConfigError naming ``hal.<key>`` unless ``out[key]`` is a finite number in
    [lo, hi] (``unit``); stores it back as a float."""
    v = out[key]
    if (
        isinstance(v, bool)
        or not isinstance(v, int | float)
        or not (math.isfinite(v) and lo <= v <= hi)
    ):
        raise ConfigError(f"hal.{key}", v, f"a number in [{lo:g}, {hi:g}] {unit}")
    out[key] = float(v)
