"""Errors a user can cause: each becomes one line on stderr and exit status ``exit_code``.

No heavy imports here, so any module (and the CLI's error handler) can import it cheaply.
"""


class EaseError(Exception):
    """Bad input, a bad file or an impossible request: one clear line, exit 2."""

    exit_code = 2


class EnvError(EaseError):
    """An unknown environment, or one that cannot be built."""


class PolicyError(EaseError):
    """An unknown policy, a policy file that is corrupt or made for another setup."""


NOT_A_POLICY = "not a policy file written by `ease track train`"  # how every file that is no policy is refused (tracking.md)


class DeviceError(EaseError):
    """A camera or pan/tilt head that cannot be opened or stops answering."""


class DeviceLost(DeviceError):
    """A camera or head that worked and then went away mid-run: the head is stopped, exit 1."""

    exit_code = 1
