"""The `ease` console script: a Ctrl-C (or SIGTERM) is answered from the first moment, imports included.

Importing the commands takes a tenth of a second or more (click, rich, NumPy); Python's own KeyboardInterrupt would
print a traceback from whichever import it cut short.  So this module, which imports nothing heavy, installs a
handler that ends the process at once with the status a Ctrl-C gets (130) before anything else is imported;
`ease_cli.cli.main` then installs its own for the run.
"""

from __future__ import annotations

import os
import signal
import sys


def _stop_while_starting(signum, frame):  # nothing has been computed yet: nothing to keep
    os.write(2, b"ease: terminated\n" if signum == signal.SIGTERM else b"ease: interrupted\n")
    os._exit(130)


def main() -> None:
    for s in (signal.SIGINT, signal.SIGTERM):
        if signal.getsignal(s) is not signal.SIG_IGN:  # a job started with & ignores SIGINT: it stays ignored
            signal.signal(s, _stop_while_starting)
    from .cli import main as run

    run()


if __name__ == "__main__":
    sys.exit(main())
