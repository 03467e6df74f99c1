"""What every command shares: one place for errors, progress bars and exit codes."""

from __future__ import annotations

import functools
import logging
import math
import os
import signal
import sys
import threading
import time
from contextlib import contextmanager
from pathlib import Path

import click

from ..errors import EaseError
from ..logs import LOG, log_to_stderr  # noqa: F401 (LOG: the commands take it from here, with the rest)


class InputError(EaseError):
    """Bad input or output path: one line on stderr, exit 2."""


def fail(msg: str, code: int = 2):
    """One line on stderr, then exit: a library's multi-line message is cut to its first line."""
    first = next((line.strip() for line in str(msg).splitlines() if line.strip()), "failed")
    click.echo(f"ease: error: {first}", err=True)
    sys.exit(code)


def _known_errors():
    try:
        from ..core.encoder import EncoderError
        from ..core.predictor import CheckpointError
        from ..io.annotations import AnnotationError
        from ..io.outputs import OutputError
        from ..io.video import VideoError
        from ..metrics import ScoreError
    except Exception:  # noqa: BLE001  torch half-imported (a Ctrl-C during its import): only ours can be told apart
        return (EaseError,)
    return (EaseError, VideoError, EncoderError, CheckpointError, OutputError, AnnotationError, ScoreError)


# ---------------------------------------------------------------- Ctrl-C and SIGTERM: one way to be stopped

TERMINATED = "ease: terminated"  # a SIGTERM's KeyboardInterrupt (a command that knows what it kept says more)
REPEAT_S = 1.0  # a signal this soon after the last one raised is the same request (timeout, group kills send it twice)
_stops = {"raised_at": None, "sigint_ignored": False}


# Modules whose import runs native code that calls back into Python (torch: its C++ start-up, e.g.
# ``torch._C._c10d_init()``): a KeyboardInterrupt raised in such a callback crosses C++ that cannot pass it on,
# and the process aborts (exit 134, a dump of C++ and Python frames).  A stop while one of them is being
# imported waits for the import's end.
NATIVE_IMPORTS = ("torch",)
IMPORT_POLL_S = 0.02


def _importing_native() -> bool:
    for name in NATIVE_IMPORTS:
        spec = getattr(sys.modules.get(name), "__spec__", None)
        if getattr(spec, "_initializing", False):
            return True
    return False


def _after_native_import(signum: int) -> None:
    """Deliver ``signum`` again once no module of NATIVE_IMPORTS is being imported (watched from a helper thread;
    the handler then runs in the main thread, where the import has returned)."""

    def wait_then_send():
        while _importing_native():
            time.sleep(IMPORT_POLL_S)
        signal.pthread_kill(threading.main_thread().ident, signum)  # the signal itself: it wakes a wait, and meets the
        # handler in place then (the default one, once the command has ended, acts as the signal would have)

    threading.Thread(target=wait_then_send, name="ease-stop-after-import", daemon=True).start()


def _stop_signal(signum, frame):
    """SIGINT, and SIGTERM as if it were SIGINT: a KeyboardInterrupt, so every Ctrl-C path runs on either
    (partial outputs, checkpoints, the head's stop)."""
    if _importing_native():
        return _after_native_import(signum)
    now = time.monotonic()
    if _stops["raised_at"] is not None and now - _stops["raised_at"] < REPEAT_S:
        return  # raised again, it would cut short the saving the first one started
    _stops["raised_at"] = now
    if signum == signal.SIGTERM:
        ctrl_c = signal.getsignal(signal.SIGINT)
        if ctrl_c is signal.SIG_IGN and not _stops["sigint_ignored"]:
            return  # a command ignores Ctrl-C for now (a save that must not be cut short): this too
        if callable(ctrl_c) and ctrl_c not in (_stop_signal, signal.default_int_handler):
            return ctrl_c(signal.SIGTERM, frame)  # a command's own Ctrl-C (track train: stop after this step); it may tell
        raise KeyboardInterrupt(TERMINATED)
    raise KeyboardInterrupt


@contextmanager
def sigterm_as_interrupt():
    """For the block, SIGTERM (what `timeout`, systemd and Slurm send) acts as Ctrl-C: KeyboardInterrupt,
    or the command's own Ctrl-C handler.  A repeat within REPEAT_S is dropped.  A SIGINT ignored when the
    block starts (a job started with & from a script) stays ignored; SIGTERM still stops it."""
    if signal.getsignal(signal.SIGTERM) is _stop_signal:  # installed further out (main(), then handle_errors)
        yield
        return
    try:
        old = {s: signal.getsignal(s) for s in (signal.SIGINT, signal.SIGTERM)}
        _stops["sigint_ignored"] = old[signal.SIGINT] is signal.SIG_IGN
        for s, h in old.items():
            if h is not signal.SIG_IGN:
                signal.signal(s, _stop_signal)
    except ValueError:  # not the main thread (CliRunner in a thread): only the main thread may set handlers
        yield
        return
    _stops["raised_at"] = None
    try:
        yield
    except click.exceptions.Abort as e:  # a stop that click caught outside every command (an option's callback
        if not by_sigterm(e):  # importing torch): main() would say "interrupted", also for a SIGTERM
            raise
        click.echo(TERMINATED, err=True)
        sys.exit(130)
    finally:
        for s, h in old.items():
            if h is not signal.SIG_IGN:
                signal.signal(s, h if h is not None else signal.SIG_DFL)  # None: set from C; the default is all we can do


def stop_at_once_from_now() -> None:
    """From here to the process's exit a Ctrl-C or SIGTERM ends it at once, with the exit status of a stop:
    the run has said its last line, and a second Ctrl-C landing in the interpreter's shutdown would print a
    traceback from its threading module instead."""
    for s in (signal.SIGINT, signal.SIGTERM):
        if signal.getsignal(s) is not signal.SIG_IGN:
            signal.signal(s, lambda signum, frame: os._exit(130))


def by_sigterm(e: BaseException) -> bool:
    """Whether the stop ``e`` came from a SIGTERM: the KeyboardInterrupt it raised (TERMINATED) is ``e``, or
    the one ``e`` was raised from or while handling (a command's own "ease: interrupted; kept ...")."""
    seen = set()
    while e is not None and id(e) not in seen:
        if isinstance(e, KeyboardInterrupt) and e.args == (TERMINATED,):
            return True
        seen.add(id(e))
        e = e.__cause__ or e.__context__
    return False


def stop_message(e: KeyboardInterrupt) -> str:
    """The last line a stop prints: the command's own ("ease: interrupted; kept ..."), or where it has
    nothing more to say "ease: interrupted" -- with "terminated" for "interrupted" when a SIGTERM
    stopped it, wherever in the run the signal landed."""
    said = str(e.args[0]) if e.args else "ease: interrupted"
    if said.startswith("ease: interrupted") and by_sigterm(e):
        return TERMINATED + said[len("ease: interrupted"):]
    return said


def handle_errors(fn):
    @functools.wraps(fn)
    def wrapper(*a, **kw):
        try:
            with sigterm_as_interrupt():  # main() installs it for the whole run; this covers in-process callers
                return fn(*a, **kw)
        except KeyboardInterrupt as e:  # first: telling other errors apart imports modules, which a Ctrl-C may have cut short
            # a command that knows what it kept says so (one line); otherwise the general promise
            click.echo(stop_message(e), err=True)
            sys.exit(130)
        except Exception as e:
            if isinstance(e, _known_errors()):
                fail(str(e), getattr(e, "exit_code", 2))
            if isinstance(e, BrokenPipeError):
                sys.exit(0)
            if isinstance(e, OSError):  # a file that could not be read or written mid-run (disk full, unplugged drive)
                fail(f"{e.filename}: {e.strerror}" if e.filename and e.strerror else str(e))
            raise

    return wrapper


OPENCV_WHEELS = ("opencv-python-headless", "opencv-python", "opencv-contrib-python-headless", "opencv-contrib-python")


def opencv_clash() -> str | None:
    """One line naming the OpenCV wheels installed side by side, or None when there is one.

    Every OpenCV wheel installs the same ``cv2`` package, so two of them overwrite each
    other's files and ``import cv2`` gets whichever came last (a package that asks for
    ``opencv-python`` can pull in a 5.x build beside our headless 4.x, and 5.x has no
    CascadeClassifier).  Read from the installed ``*.dist-info`` folders: nothing is imported, and
    one listing of each site folder costs about a millisecond (``importlib.metadata`` took 40)."""
    wanted = {name.replace("-", "_"): name for name in OPENCV_WHEELS}
    found = []
    for folder in dict.fromkeys(sys.path):  # wheels clash within one folder (the same cv2/ there), not across
        try:
            entries = [e for e in os.listdir(folder or ".") if e.startswith("opencv") and e.endswith(".dist-info")]
        except OSError:
            continue
        here = sorted({f"{wanted[n.lower()]} {v}" for n, _, v in (e[: -len(".dist-info")].partition("-") for e in entries)
                       if n.lower() in wanted}, key=lambda f: OPENCV_WHEELS.index(f.split()[0]))
        if len(here) > len(found):
            found = here
    if len(found) < 2:
        return None
    extra = [f.split()[0] for f in found if not f.startswith("opencv-python-headless ")]
    return (f"{len(found)} OpenCV wheels share one cv2 module here ({', '.join(found)}) and break each other: "
            f"pip uninstall {' '.join(extra)} && pip install --force-reinstall --no-deps 'opencv-python-headless>=4.8,<5'")


def apply_options(fn, opts):
    """Decorate ``fn`` with click options ``opts``, the first listed shown first in --help."""
    for opt in reversed(opts):
        fn = opt(fn)
    return fn


# ---------------------------------------------------------------- how much to say: -q / -v on every command

_state = {"verbosity": 0}  # -1 quiet, 0 normal, 1+ verbose


def _set_verbosity(ctx, param, value):
    ctx.meta[f"ease.{param.name}"] = value  # each flag's own callback; they may come in either order
    quiet_, verbose = ctx.meta.get("ease.quiet", False), ctx.meta.get("ease.verbose", 0)
    _state["verbosity"] = -1 if quiet_ else int(verbose or 0)
    level = {-1: logging.ERROR, 0: logging.WARNING}.get(_state["verbosity"], logging.INFO)
    log_to_stderr(level)


def _set_threads(ctx, param, value):
    if value is None:
        return
    import cv2
    import torch

    torch.set_num_threads(value)
    cv2.setNumThreads(value)


def refuse_repeated_options(cmd: click.Command) -> None:
    """On ``cmd`` and every command under it: an option that takes one value, given twice, is refused (click
    would keep the last silently: ``--sim Room --sim City`` ran City), and so are -q and -v together."""
    if isinstance(cmd, click.Group):
        for sub in cmd.commands.values():
            refuse_repeated_options(sub)
    parse = cmd.parse_args

    def parse_args(ctx: click.Context, args: list[str]) -> list[str]:
        if not ctx.resilient_parsing and not set(args) & set(ctx.help_option_names):  # completion; a line asking for help
            _, _, order = cmd.make_parser(ctx).parse_args(args=list(args))
            named = [p for p in order if isinstance(p, click.Option)]
            for opt in dict.fromkeys(named):
                if named.count(opt) > 1 and not (opt.multiple or opt.count or opt.is_flag):
                    raise click.UsageError(f"{_spelled(opt)} given twice: give it once", ctx)
            if {"quiet", "verbose"} <= {p.name for p in named}:
                raise click.UsageError("-q and -v contradict each other: give one", ctx)
        return parse(ctx, args)

    cmd.parse_args = parse_args


def _spelled(opt: click.Option) -> str:
    """An option as its help shows it: its long name where it has one."""
    return max(opt.opts, key=len)


# options a group (`ease track`) shares with its subcommands in the same meaning; --steps (an episode's cap there, the
# training's length in `track train`) and --seed (the first episode's; the training's) are not among them
SAME_MEANING = ("sim_env", "encoder", "predictor", "no_events", "quiet", "verbose", "threads")


def refuse_group_options(ctx: click.Context) -> None:
    """A group that does work itself (`ease track`), asked to run one of its subcommands: its own options given on the
    command line would be dropped without a word (`ease track --sim City train` trained on Room), so each is refused,
    saying where it goes."""
    from click.core import ParameterSource

    sub = ctx.command.commands[ctx.invoked_subcommand]
    sub_ctx = click.Context(sub, info_name=ctx.invoked_subcommand, parent=ctx)  # its --help is the one to see
    argv = sys.argv[1:]
    before = argv[:argv.index(ctx.invoked_subcommand)] if ctx.invoked_subcommand in argv else []
    for p in ctx.command.params:
        if isinstance(p, click.Option) and ctx.get_parameter_source(p.name) == ParameterSource.COMMANDLINE:
            name = next((o for o in p.opts if o in before), _spelled(p))  # as typed, where it can be told
            path = sub_ctx.command_path
            same = [q for q in sub.params if isinstance(q, click.Option) and q.name == p.name and name in q.opts]
            if same and p.name in SAME_MEANING:
                raise click.UsageError(f"{name} goes after the command's name: `{path} {name} ...`", sub_ctx)
            raise click.UsageError(f"{name} is an option of `{ctx.command_path}` itself, not of `{path}`"
                                   + (f", whose own {name} means another thing" if same else ""), sub_ctx)


EVERY_COMMAND_OPTIONS = ("-q", "--quiet", "-v", "--verbose", "--threads")  # what add_verbosity_options puts on every command


def add_verbosity_options(group: click.Group) -> None:
    """-q/--quiet, -v/--verbose and --threads on every command of ``group`` (and of its subgroups)."""
    for cmd in group.commands.values():
        if isinstance(cmd, click.Group):
            add_verbosity_options(cmd)
            if not cmd.invoke_without_command:  # a group that does work itself (`ease track`) takes them too
                continue
        cmd.params[len(cmd.params):] = [
            click.Option(["--threads"], type=Threads(1, 256), default=None, expose_value=False, callback=_set_threads,
                         envvar="EASE_THREADS", help="CPU threads for torch and OpenCV [$EASE_THREADS, else all cores]."),
        ]
        has_json = any(isinstance(p, click.Option) and "--json" in p.opts for p in cmd.params)
        cmd.params[:0] = [
            click.Option(["-q", "--quiet"], is_flag=True, expose_value=False, is_eager=True, callback=_set_verbosity,
                         help="Only errors: no progress, tables, messages or warnings" +
                              (" (output asked for, as --json, still prints)." if has_json else "; the files asked for are still written.")),
            click.Option(["-v", "--verbose"], count=True, expose_value=False, is_eager=True, callback=_set_verbosity,
                         help="Also say what runs: models, settings, timings (on stderr)."),
        ]


class Threads(click.IntRange):
    """--threads, which $EASE_THREADS also sets: a bad value from there is named as coming from there."""

    def convert(self, value, param, ctx):
        from click.core import ParameterSource

        try:
            return super().convert(value, param, ctx)
        except click.BadParameter:
            if ctx is not None and param is not None and ctx.get_parameter_source(param.name) == ParameterSource.ENVIRONMENT:
                raise click.UsageError(f"$EASE_THREADS={value!r}: not a whole number of threads from 1 to 256 (it sets "
                                       "--threads)", ctx) from None
            raise


class Finite(click.FloatRange):
    """click.FloatRange that also refuses nan and inf (which float() takes): no option means either."""

    name = "number"

    def _describe_range(self) -> str:
        """The range --help shows: none when there is no bound (click would print ``x<=None``)."""
        return "" if self.min is None and self.max is None else super()._describe_range()

    def convert(self, value, param, ctx):
        v = super().convert(value, param, ctx)
        if not math.isfinite(v):
            self.fail(f"{value!r} is not a finite number", param, ctx)
        return v


def from_config(name: str) -> str:
    """" (set in FILE [table] key)" when the running command's option ``name`` (its parameter name)
    took its value from the config file (ease.toml), else "": an error about a value the user never
    typed names where it was set."""
    from click.core import ParameterSource

    ctx = click.get_current_context(silent=True)
    if ctx is None or ctx.get_parameter_source(name) != ParameterSource.DEFAULT_MAP or "ease.config" not in ctx.meta:
        return ""
    path, origins = ctx.meta["ease.config"]
    chain = []
    c = ctx
    while c.parent is not None:  # the command's names below the root group: ("track", "eval") -> "track.eval"
        chain.append(c.info_name)
        c = c.parent
    where = origins.get((".".join(reversed(chain)), name))
    return f" (set in {path} {where})" if where else f" (set in {path})"


def quiet() -> bool:
    return _state["verbosity"] < 0


def verbosity_flags() -> list[str]:
    """The -q / -v flags that give a nested command this run's verbosity (each command sets it anew)."""
    v = _state["verbosity"]
    return ["-q"] if v < 0 else ["-v"] * v


def check_run_output(output, checkpoint: Path, resume: bool, overwrite: bool, what: str) -> None:
    """-o of a training command: a saved run there is gone on with (--resume) or started afresh over
    (--overwrite), never either unasked; a file there with no run to go on from (``what``) is replaced only
    with --overwrite."""
    if resume and overwrite:
        raise InputError(f"--resume goes on with the run saved at {output}, --overwrite starts afresh over it: give one")
    if not resume and not overwrite and checkpoint.is_file():
        raise InputError(f"{output}: a training run is saved there ({checkpoint}); --resume to go on with it, "
                         "--overwrite to start afresh over it, or choose another -o")
    if not overwrite and not checkpoint.is_file() and Path(output).exists():
        raise InputError(f"{output}: {what} is saved there (with no training checkpoint {checkpoint} to "
                         f"{'resume' if resume else 'go on with'}); --overwrite to replace it, or choose another -o")


def distinct_files(outputs: dict, inputs: dict | None = None) -> None:
    """Refuse (InputError) an output file that is an input or another output: writing it would
    destroy the input, or two outputs would write into one file.  ``outputs`` and ``inputs``:
    {option name: path or None}."""
    import os

    def same(a: Path, b: Path) -> bool:  # one file by any spelling: case on Windows and macOS, hard links
        if os.path.normcase(a) == os.path.normcase(b):
            return True
        try:
            return a.exists() and b.exists() and os.path.samefile(a, b)
        except OSError:
            return False

    seen: list = []  # (resolved path, role, option)
    for name, path in (inputs or {}).items():
        if path:
            seen.append((Path(path).resolve(), "input", name))
    for name, path in outputs.items():
        if not path:
            continue
        key = Path(path).resolve()
        for other_path, role, other in seen:
            if same(key, other_path):
                raise InputError(f"{name} {path}: the same file as the {role} {other}; give another path")
        seen.append((key, "output", name))


def say(message: str, err: bool = False) -> None:
    """A status line for a person (not data): on stdout (stderr with ``err``: when stdout carries JSON), unless -q."""
    if not quiet():
        click.echo(message, err=err)


def interactive() -> bool:
    """Whether a person watches stderr: progress goes there, so `--json | jq` still shows it (never with -q)."""
    return not quiet() and sys.stderr.isatty()


@contextmanager
def progress(description: str, total: int | None, enabled: bool, completed: int = 0):
    """A rich progress bar on stderr when it is a terminal (stdout may be piped); nothing otherwise.

    ``completed``: work already done (a resumed run starts its bar there)."""
    if not enabled:
        yield lambda n=1, **fields: None
        return
    from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn, TimeRemainingColumn

    cols = [TextColumn("{task.description}"), BarColumn(), MofNCompleteColumn(), TextColumn("{task.fields[rate]}"), TimeElapsedColumn(), TimeRemainingColumn()]
    from rich.console import Console

    with Progress(*cols, transient=False, console=Console(stderr=True)) as p:
        task = p.add_task(description, total=total, rate="", completed=completed)
        state = {"n": completed}

        def advance(n=1, **fields):
            state["n"] += n
            p.update(task, advance=n, **fields)
            if total is not None and state["n"] > total:  # container metadata lied
                p.update(task, total=state["n"])

        yield advance


def env_id(name: str) -> str:
    """Room, Room-L2, ease/Room-L2-v0 ... -> the registered simulator id."""
    from ..track import ENV_IDS

    by_lower = {e.lower(): e for e in ENV_IDS}  # room-l2 and ROOM work as Room-L2 and Room
    name = name.strip()
    for candidate in (name, f"ease/{name}-v0", f"ease/{name}-L0-v0", f"ease/{name}"):
        if candidate.lower() in by_lower:
            return by_lower[candidate.lower()]
    names = sorted({e.split("/")[1].rsplit("-", 2)[0] for e in ENV_IDS})
    raise InputError(f"unknown environment {name!r}: choose {', '.join(names)}, with a level -L0 .. -L4 (see `ease sim list`)")


MAX_SEED = 2**63 - 1  # every --seed of `ease track` and `ease sim`: what torch's and NumPy's generators all take


def check_seeds(seed: int, episodes: int) -> None:
    """Episodes take the seeds SEED, SEED+1, ...: the last must be a seed too."""
    if seed + episodes - 1 > MAX_SEED:
        raise InputError(f"--seed {seed} with --episodes {episodes}: the episodes' seeds would pass {MAX_SEED} (2^63 - 1); "
                         f"give --seed {MAX_SEED - episodes + 1} or lower")


def output_format(path: str, known: tuple[str, ...], option: str = "") -> str:
    """The format named by an output file's extension; an unknown one is an error, never a silent default."""
    ext = Path(path).suffix.lower().lstrip(".")
    if ext not in known:
        raise InputError(f"{option + ' ' if option else ''}{path}: unknown output format {('.' + ext) if ext else '(no extension)'}; "
                         "use " + " or ".join(f".{k}" for k in known))
    return ext
