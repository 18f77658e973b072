"""RaffError and SourceText, where the RAFF parser has always offered them (defined in `cinegen_app.errors`,
below the RAFF and URDF readers both)."""

from ..errors import RaffError, SourceText

__all__ = ["RaffError", "SourceText"]
