"""Exception types of orthoglide_ros: every one the package defines lives here.

Callers catch these; the command line turns them into exit code 2 and one line on stderr,
the nodes into a refusal on their status topic. Nothing else in the package raises bare
``ValueError`` for user-facing problems.
"""


class OrthoglideError(Exception):
    """Base class of every error this package reports to a user."""


class ConfigError(OrthoglideError):
    """The machine description or a parameter is invalid; the message names the key."""


class KinematicsError(OrthoglideError):
    """A position has no solution in the machine's working or assembly mode.

    ``sample`` is the index of the first failing point of a chunk, when the caller passed one.
    """

    def __init__(self, message: str, sample: int | None = None) -> None:
        super().__init__(message)
        self.sample = sample


class WorkspaceError(OrthoglideError):
    """A workspace design question has no answer (e.g. bounds that admit no cube)."""


class MessageError(OrthoglideError):
    """An incoming message is malformed (wrong names, lengths, frame, NaN, stamps)."""


class PlanningError(OrthoglideError):
    """A target or path is refused, or no motion within the limits exists; the message says why."""


class ProgramError(OrthoglideError):
    """A part program is unreadable or refused: ``file:line: reason`` (LinuxCNC wording)."""

    def __init__(self, file: str, line: int, reason: str) -> None:
        super().__init__(f'{file}:{line}: {reason}')
        self.file, self.line, self.reason = file, line, reason


class PanelError(OrthoglideError):
    """An operator-panel request that cannot be served: a malformed command, a client without
    control, a wrong access token (the nodes' own refusals come back as they are)."""


class JobError(OrthoglideError):
    """A job command (load, start, hold, resume, abort, MDI) that cannot be done now: the reason."""

class DriveRefusal(OrthoglideError):
    """A request or command the drive does not accept in its state; the message says why."""


class StopPlanningError(OrthoglideError):
    """Ruckig found no stop trajectory (only for invalid limits or a non-finite state)."""


class SuiteError(OrthoglideError):
    """The suite did not come up, a service refused, or a job step timed out."""


# --- bags (orthoglide_ros.bag): one exception per way a bag can be unusable --------------------
class BagError(OrthoglideError):
    """A bag cannot be written or read; the message says which file and why."""


class NotMcapError(BagError):
    """The file does not start with the MCAP magic bytes."""


class EmptyBagError(BagError):
    """The file is empty, or a valid MCAP file holds no messages."""


class TruncatedBagError(BagError):
    """The file ends before anything usable (not even one complete chunk)."""


class CorruptBagError(BagError):
    """A record is malformed: bad length, failed CRC, unknown compression."""


class UnknownSchemaError(BagError):
    """A channel has no schema, an encoding other than ros2msg/cdr, or a type we cannot decode."""


class DecodeError(BagError):
    """A CDR message does not match its type (too short, bad lengths, wrong encapsulation)."""


class DefinitionNotFoundError(BagError):
    """No installed .msg file defines a message type (or one of its dependencies)."""
