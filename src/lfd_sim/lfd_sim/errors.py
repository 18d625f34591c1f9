"""The base of every error of lfd_sim: `except LfdSimError` catches them all. Each error also
derives from the built-in exception it is a kind of (ValueError, LookupError, RuntimeError),
so code that catches those goes on catching it."""

from __future__ import annotations


class LfdSimError(Exception):
    """An error of lfd_sim; the message says what went wrong and where."""
