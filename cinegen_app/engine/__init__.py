"""The engine: one robot's fixed-rate loop from sensor readings to joint motion (`core.Engine`), in
the app's process or in one of its own (`remote.ProcessEngine` driving `host`, over the commands of
`protocol`), with the targets it builds (`targets`), the protocols it is given (`types`) and the
statistics it keeps (`stats`). docs/engine.md tells the whole story."""

from .core import REHEARSE_WINDOW_S, STARTUP_GRACE_S, Engine
from .stats import EngineStats, TickRecord
from .targets import apply_delta
from .types import ENGINE_KINDS, Attachment

__all__ = ["Engine", "EngineStats", "TickRecord", "apply_delta", "Attachment", "ENGINE_KINDS",
           "REHEARSE_WINDOW_S", "STARTUP_GRACE_S"]
