"""The command-line entries, one module each: `cinegen_app.cli` parses the arguments and dispatches here.

serve, check, import / export (`convert`), replay, publish, robot-sim, sensor, fake-device, task.
No library package imports this one (pyproject.toml's import contracts say so).
"""
