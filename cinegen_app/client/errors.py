"""The exceptions the headless client raises."""

from __future__ import annotations


class ClientError(RuntimeError):
    """Anything that goes wrong talking to the server (refused, closed, mismatched, ambiguous label ...)."""


class ClientTimeout(ClientError, TimeoutError):
    """A wait (connect, wait_for, wait_for_scene) ran out of time."""
