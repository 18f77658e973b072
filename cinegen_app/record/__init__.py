"""Recording sessions: MCAP files (JSON or ROS 2), reading them back, CSV export.

    from cinegen_app.record import SessionRecorder, open_recording, export_csv

Each name is imported when first used (PEP 562): `import cinegen_app.record` loads neither mcap nor
the kinematics.
"""

__all__ = ["SessionRecorder", "Recorder", "open_recording", "Recording", "RecordingError", "export_csv"]

_LAZY = {"SessionRecorder": "session", "Recorder": "recorder", "open_recording": "reader", "Recording": "reader",
         "RecordingError": "reader", "export_csv": "csv_export"}


def __getattr__(name: str):
    if name in _LAZY:
        from importlib import import_module

        return getattr(import_module(f"{__name__}.{_LAZY[name]}"), name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
