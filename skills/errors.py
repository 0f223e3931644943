"""The exceptions the package raises on purpose; anything else is a bug."""


class SkillsError(Exception):
    """Base of every error the package raises deliberately."""


class ConfigError(SkillsError):
    """A cell, tree or policy file is invalid.

    The message names the file, the line, the key path, the value and what is allowed, e.g.
    ``cells/ram.yaml:14: slot.clearance must be > 0 m, got -0.0002``.
    """


class BusyError(SkillsError):
    """An output is being written by another process (the message names it)."""


class PortError(SkillsError):
    """A node read a port value it cannot use (the wrong type, outside the node's range)."""


class RobotError(SkillsError):
    """The robot cannot do what was asked (limits, lost connection, controller fault)."""


class VisionError(SkillsError):
    """A frame does not give a trustworthy pose: too few matches, a blank frame, no board.

    Attributes:
        reason: one line a person can act on.
        inliers: matched features that agreed with the fit (0 when there was no fit).
    """

    def __init__(self, reason: str, inliers: int = 0):
        super().__init__(f"{reason} ({inliers} inliers)")
        self.reason = reason
        self.inliers = inliers
