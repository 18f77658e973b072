"""Robot drivers: the `Driver` interface and its implementations (sim, zenoh)."""

from .base import Driver

__all__ = ["Driver"]
