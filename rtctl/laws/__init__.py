"""The five control laws, one file each, sharing the convention in :mod:`rtctl.laws.base`."""

from rtctl.laws.base import LAW_NAMES, LawSpec, available_laws, get_law

__all__ = ["LAW_NAMES", "LawSpec", "available_laws", "get_law"]
