"""The words the app and its engine process say to each other over their socket pair.

`remote.ProcessEngine` sends `(seq, Command, args)`; `host.Host` applies each with its handler in
`host.COMMANDS` (one per `Command`: a test holds the two together) and sends back batches of
`(Reply, ...)` tuples. `Call` names what a synchronous `Command.CALL` asks for. The values go over
the wire as plain strings (`.value`): an enum member would pickle by reference, slower per message.
"""

from __future__ import annotations

from enum import StrEnum

__all__ = ["Command", "Reply", "Call", "FORWARDED"]


class Command(StrEnum):
    """App → engine process."""

    READINGS = "readings"  # {sensor key: (reading or None, dragging)}
    ATTACH = "attach"  # node, sensor key, sensor name, translation, rotation
    DETACH = "detach"  # node
    RESTORE = "restore"  # node, target, passive (a restarted process)
    GUARD = "guard"  # the singularity guard's spec, or None
    GUARD_STATE = "guard_state"  # mode, state
    OPTION = "option"  # a solver option's name, value
    OBSTACLES = "obstacles"  # the obstacles list
    STEP_OPTIONS = "step_options"  # {name: value} for Engine.set_step_options
    CALL = "call"  # call id, a Call
    EXIT = "exit"
    # forwarded to the Engine method of the same name, with the same arguments
    SET_TARGET = "set_target"
    REZERO = "rezero"
    SET_PASSIVE = "set_passive"
    SET_LOCK = "set_lock"
    RELEASE_LOCK = "release_lock"
    SET_JOINT = "set_joint"
    SET_Q = "set_q"
    RESET = "reset"
    RESET_STATS = "reset_stats"
    START = "start"
    STOP = "stop"


#: The commands that are the `Engine` method of the same name.
FORWARDED = (Command.SET_TARGET, Command.REZERO, Command.SET_PASSIVE, Command.SET_LOCK,
             Command.RELEASE_LOCK, Command.SET_JOINT, Command.SET_Q, Command.RESET,
             Command.RESET_STATS, Command.START, Command.STOP)


class Reply(StrEnum):
    """Engine process → app."""

    STEP = "step"  # applied seq, q, result, targets, passive, moved_at, locks
    STATE = "state"  # as STEP, with no result (after a command)
    STATS = "stats"  # the engine's timing
    REPLY = "reply"  # call id, value
    HELLO = "hello"  # the robot is built, the engine runs
    FAILED = "failed"  # why the robot could not be built


class Call(StrEnum):
    """What a `Command.CALL` asks the engine process for."""

    STATS = "stats"
    WARMUP = "warmup"
    TICK = "tick"
