"""The "ease" logger's one stderr handler: warnings as "warning: ...", info lines as "ease: ...".

The CLI installs it for its run; a batch worker process installs it again, since a spawned process
starts with no handler and Python's last-resort one would print a bare message."""

import logging
import sys

LOG = logging.getLogger("ease")  # the core and io warn through it; -v adds its info lines


class _Format(logging.Formatter):
    def format(self, record):
        prefix = "warning: " if record.levelno >= logging.WARNING else "ease: "
        return prefix + record.getMessage()


def log_to_stderr(level: int) -> None:
    """Replace the logger's handlers with one on this process's stderr (made now: the stderr of this very run)."""
    for h in list(LOG.handlers):
        LOG.removeHandler(h)
    handler = logging.StreamHandler(sys.stderr)
    handler.setFormatter(_Format())
    LOG.addHandler(handler)
    LOG.setLevel(level)
    LOG.propagate = False
