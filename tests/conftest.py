import signal
import sys
import threading
import time
from contextlib import contextmanager

import pytest

from ease_cli.synthetic import make_video, write_truth_csv

SESSION_HANDLERS = {s: signal.getsignal(s) for s in (signal.SIGINT, signal.SIGTERM)}  # pytest's own


@pytest.fixture(autouse=True)
def signal_handlers_restored():
    """Each test ends with SIGINT and SIGTERM as the session began: main() ends by making a late stop exit at
    once, which the test process must not keep (also when a module fixture ran main() before this one)."""
    yield
    for s, h in SESSION_HANDLERS.items():
        signal.signal(s, h)


@pytest.fixture(scope="session")
def clip(tmp_path_factory):
    """A 3-shot clip with a freeze: (path, truth)."""
    d = tmp_path_factory.mktemp("clip")
    path = d / "clip.mp4"
    truth = make_video(path, scenes=(30, 30, 30), freeze=(45, 15), size=(160, 120), seed=3)
    write_truth_csv(truth, d / "clip.gt.csv", "clip.mp4")
    return path, truth


@pytest.fixture(scope="session")
def long_clip(tmp_path_factory):
    d = tmp_path_factory.mktemp("long")
    path = d / "long.mp4"
    truth = make_video(path, scenes=(60,) * 10, size=(160, 120), seed=5)
    return path, truth


@pytest.fixture
def interrupt_on_call():
    """``wrap(fn, n)``: ``fn``, except that its n-th call raises KeyboardInterrupt (a Ctrl-C arriving there)."""
    def wrap(fn, n):
        calls = {"n": 0}

        def wrapped(*a, **kw):
            calls["n"] += 1
            if calls["n"] == n:
                raise KeyboardInterrupt
            return fn(*a, **kw)

        return wrapped

    return wrap


@pytest.fixture
def python_ctrl_c():
    """Python's own Ctrl-C handler, as in a terminal, whatever the test process started with or a test left
    (a job started with & ignores SIGINT)."""
    previous = signal.signal(signal.SIGINT, signal.default_int_handler)
    yield
    signal.signal(signal.SIGINT, previous)


@pytest.fixture
def sigterm_guard():
    """A SIGTERM that ease does not catch fails the test instead of killing pytest."""
    def reached(signum, frame):
        raise RuntimeError("SIGTERM reached the test: ease did not handle it")

    old = signal.signal(signal.SIGTERM, reached)
    yield
    signal.signal(signal.SIGTERM, old)


@pytest.fixture
def signals_called_not_raised(monkeypatch):
    """interrupts_held / deliver re-raise a held signal with signal.raise_signal; in this process, after the
    OpenVINO tests have run, a real signal has crashed pytest (exit 139; not seen in a fresh process, which
    the subprocess tests use), so the handler it would reach is called instead."""
    def call_handler(signum):
        handler = signal.getsignal(signum)
        if not callable(handler):
            raise RuntimeError(f"no handler installed for signal {signum} ({handler!r})")
        handler(signum, None)

    monkeypatch.setattr(signal, "raise_signal", call_handler)
    return call_handler


@contextmanager
def handlers_kept():
    """SIGINT and SIGTERM as they were once the block ends: main() ends by making a late stop exit at once,
    which the test process must not keep."""
    saved = {s: signal.getsignal(s) for s in (signal.SIGINT, signal.SIGTERM)}
    try:
        yield
    finally:
        for s, h in saved.items():
            signal.signal(s, h)


@pytest.fixture
def rig():
    """``start(protocol, **HilServer options)`` -> (server, its thread, its report when it ends): the HIL rig in
    process, over a real pty and HTTP; every rig started is stopped after the test."""
    from ease_cli.track.devices.server import HilServer

    servers = []

    def start(protocol="pelco-d", **kw):
        srv = HilServer("ease/Room-L0-v0", protocol, **kw).start()
        result = {}
        thread = threading.Thread(target=lambda: result.update(srv.run()), daemon=True)
        thread.start()
        servers.append((srv, thread))
        return srv, thread, result

    yield start
    for srv, thread in servers:
        srv.stopping.set()
        thread.join(timeout=5)


def pull_the_plug_after(srv, steps: int) -> None:
    """Once the rig ``srv`` has run ``steps`` steps, it goes away: the port and the stream with it."""
    def pull():
        deadline = time.monotonic() + 60
        while srv.report.steps < steps and time.monotonic() < deadline:
            time.sleep(0.05)
        srv.stopping.set()

    threading.Thread(target=pull, daemon=True).start()


def ease_ok(*args):
    """`ease ARGS` through main(), outside any test's monkeypatch (a module fixture's setup); it must succeed."""
    from ease_cli.cli import main

    argv = sys.argv
    sys.argv = ["ease", *args]
    try:
        with handlers_kept():
            main()
    except SystemExit as e:
        assert not e.code, e.code
    finally:
        sys.argv = argv


def run_main(monkeypatch, capsys, *args):
    """`ease ARGS` as the console script runs it (main(): usage errors as one line) -> (exit status, stdout, stderr)."""
    from ease_cli.cli import main

    monkeypatch.setattr(sys, "argv", ["ease", *args])
    try:
        with handlers_kept():
            main()
        code = 0
    except SystemExit as e:
        code = e.code or 0
    out, err = capsys.readouterr()
    return code, out, err


def one_error_line(code, err, *parts):
    """Bad input as the project says it must end: exit 2 and one line "ease: error: ..." holding each of ``parts``."""
    lines = [ln for ln in err.splitlines() if ln.strip()]
    assert code == 2 and len(lines) == 1 and lines[0].startswith("ease: error: "), (code, err)
    for part in parts:
        assert part in lines[0], lines[0]
    assert "Traceback" not in err
    return lines[0]
