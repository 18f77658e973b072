"""The command-line entries (`cinegen serve | check | import | export | replay | publish | robot-sim |
sensor | fake-device | task`), one module each; `cinegen_app.cli` parses the arguments and
dispatches here. No library package imports this one."""
