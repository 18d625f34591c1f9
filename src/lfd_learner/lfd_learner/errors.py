"""The base of every error of lfd_learner: `except LfdLearnerError` catches them all. Each error also
derives from the built-in exception it is a kind of (ValueError, LookupError, RuntimeError),
so code that catches those goes on catching it."""

from __future__ import annotations


class LfdLearnerError(Exception):
    """An error of lfd_learner; the message says what went wrong and where."""
