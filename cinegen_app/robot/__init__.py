"""Robot link: command shaper, drivers (sim, zenoh), enable/stop/watchdog state machine. No viser here.

    from cinegen_app.robot import RobotLink, Shaper, joint_limits, make_link
"""

from .drivers.base import Driver
from .factory import add_driver_arguments, make_driver, make_link
from .limits import JointLimits, joint_limits
from .link import RobotEvent, RobotLink, RobotStatus
from .messages import JointState, MessageError
from .shaper import Shaper

__all__ = ["Driver", "JointLimits", "JointState", "MessageError", "RobotEvent", "RobotLink", "RobotStatus",
           "Shaper", "add_driver_arguments", "joint_limits", "make_driver", "make_link"]
