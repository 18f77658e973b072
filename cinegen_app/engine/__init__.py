"""The engine: one robot's fixed-rate loop from sensor readings to joint motion, in the app's process or in one of its own.

`core.Engine` is the loop; `remote.ProcessEngine` runs it in an engine process (`host`), the two
sides speaking the commands of `protocol`; `targets` turns readings into solver targets, `types`
holds the protocols the engine is given, `stats` its statistics, `clock` its clock and `prepare`
compiles the kernels. docs/engine.md tells the whole story.
"""

from .core import REHEARSE_WINDOW_S, STARTUP_GRACE_S, Engine
from .stats import EngineStats, TickRecord
from .targets import apply_delta
from .types import ENGINE_KINDS, Attachment

__all__ = ["Engine", "EngineStats", "TickRecord", "apply_delta", "Attachment", "ENGINE_KINDS",
           "REHEARSE_WINDOW_S", "STARTUP_GRACE_S"]
