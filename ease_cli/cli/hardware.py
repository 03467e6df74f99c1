"""Real hardware: `ease track --device` (the closed loop on a camera and a serial pan/tilt head),
`ease track calibrate`, and `ease sim serve` (the simulator posing as both, for testing)."""

from __future__ import annotations

import json
import math
import sys
import time

import click

from ..interrupts import deliver, interrupts_held
from .common import (
    LOG,
    MAX_SEED,
    Finite,
    InputError,
    apply_options,
    by_sigterm,
    distinct_files,
    env_id,
    fail,
    handle_errors,
    interactive,
    output_format,
    progress,
    quiet,
    say,
)

PROTOCOL_NAMES = ("pelco-d", "visca", "ascii")
SEED = click.IntRange(0, MAX_SEED)  # a simulator seed: every --seed of `ease track` and `ease sim` (Gymnasium takes none
# below 0; torch.manual_seed, which `ease track train` seeds, none of 2**64 or more)


STANDARD_BAUDS = (300, 600, 1200, 2400, 4800, 9600, 14400, 19200, 38400, 57600, 115200, 230400, 250000, 460800, 500000,
                  576000, 921600, 1000000, 1152000, 1500000, 2000000, 2500000, 3000000, 3500000, 4000000)


class BaudRate(click.IntRange):
    """A whole number of bauds within the range; one that no serial port commonly uses (9601) is warned of."""

    name = "baud rate"

    def convert(self, value, param, ctx):
        try:
            v = int(str(value).strip())
        except ValueError:
            self.fail(f"{value!r} is not a baud rate (a whole number, e.g. 9600)", param, ctx)
        v = super().convert(v, param, ctx)
        if v not in STANDARD_BAUDS:
            LOG.warning(f"--baud {v} is not a standard rate ({', '.join(map(str, STANDARD_BAUDS[3:11]))}, ...): "
                        "check it against the head's manual")
        return v


def refuse_given(ctx: click.Context, names, where: str) -> None:
    """Refuse (one line) the options among ``names`` (parameter names) that the user gave -- on the command
    line or through an environment variable -- where they do nothing: "--baud only applies with --device and
    --camera".  A default, also one from the config file, is never refused: only what was typed."""
    from click.core import ParameterSource

    given = (ParameterSource.COMMANDLINE, ParameterSource.ENVIRONMENT)
    used = [f"--{n.replace('_', '-')}" for n in names if ctx.get_parameter_source(n) in given]
    if used:
        raise InputError(f"{', '.join(used)} {'only apply' if len(used) > 1 else 'only applies'} with {where}")


def _range(ctx, param, value):
    if value is None:
        return None
    try:
        lo, hi = (float(v) for v in value.split(":"))
    except ValueError:
        raise click.BadParameter("use LOW:HIGH in views from the start, e.g. -1.5:1.5") from None
    if not lo < 0 < hi:
        raise click.BadParameter("LOW must be below 0 and HIGH above it (the head starts at 0)")
    return lo, hi


def _box(ctx, param, value):
    if value is None:
        return None
    try:
        box = tuple(float(v) for v in value.split(","))
    except ValueError:
        box = ()
    if len(box) != 4 or box[2] <= 0 or box[3] <= 0:
        raise click.BadParameter("use X,Y,W,H in camera pixels, W and H above 0")
    return box


def head_options(fn=None, *, dry_run: bool = True):
    """The options that say how to reach a camera and a head (ease track --device, ease track calibrate).

    ``dry_run=False`` leaves out ``--dry-run``: calibration must watch the head move."""
    if fn is None:
        return lambda f: head_options(f, dry_run=dry_run)
    opts = [
        click.option("--device", metavar="PORT", help="Serial port of the pan/tilt head, e.g. /dev/ttyUSB0 (real hardware)."),
        click.option("--camera", metavar="SRC", help="Camera: an index (0), /dev/video0, rtsp://..., http://.../stream.mjpg or a video file."),
        click.option("--protocol", type=click.Choice(PROTOCOL_NAMES), default="pelco-d", show_default=True,
                     help="Head protocol: pelco-d (2400 baud), visca (9600) or ascii (115200; examples/pan_tilt_ascii)."),
        click.option("--baud", type=BaudRate(300, 4_000_000), default=None, help="Baud rate [the protocol's]."),
        click.option("--address", type=click.IntRange(0, 255), default=None, help="Head address [1; pelco-d 1-255, visca 1-7]."),
        *([click.option("--dry-run", is_flag=True, help="Do not open the port: log the bytes that would be sent.")] if dry_run else []),
        click.option("--camera-timeout", type=Finite(0.1, None), default=5.0, show_default=True,
                     help="Seconds without a frame before the stream counts as lost (the head stops, exit 1)."),
    ]
    return apply_options(fn, opts)


def motion_options(fn):
    """How the policy's actions become speed commands (ease track --device)."""
    opts = [
        click.option("--profile", type=click.Path(dir_okay=False), help="Device profile from `ease track calibrate`."),
        click.option("--invert-pan", is_flag=True, help="Swap left and right."),
        click.option("--invert-tilt", is_flag=True, help="Swap up and down."),
        click.option("--speed-scale", type=Finite(0, 1, min_open=True), default=1.0, show_default=True,
                     help="Scale every speed (after the profile)."),
        click.option("--command-rate", type=Finite(1, 100), default=20.0, show_default=True,
                     help="At most this many commands a second."),
        click.option("--watchdog", type=Finite(0.05, None), default=0.5, show_default=True,
                     help="Stop the head when the loop sends nothing for this many seconds."),
        click.option("--pan-range", callback=_range, metavar="LOW:HIGH", help="Soft pan limits in views from the start (dead-reckoned)."),
        click.option("--tilt-range", callback=_range, metavar="LOW:HIGH", help="Soft tilt limits in views from the start (dead-reckoned)."),
        click.option("--box", callback=_box, metavar="X,Y,W,H", help="The target's box in the first camera frame (OpenCV tracker policies)."),
    ]
    return apply_options(fn, opts)


def _warn(message: str) -> None:
    LOG.warning(message)


def require_hardware(device, camera, dry_run) -> None:
    """Refuse (one line) a run that names no head or no camera.  ``dry_run`` None: the command has no --dry-run."""
    if not device:
        raise InputError("say which head: --device PORT (e.g. /dev/ttyUSB0" + ("; --dry-run to only log the bytes)" if dry_run is not None else ")"))
    if not camera:
        raise InputError("say which camera: --camera 0 | /dev/video0 | rtsp://... | http://.../stream.mjpg | FILE")


def open_hardware(device, camera, protocol, baud, address, dry_run, camera_timeout, *, mapping=None, command_rate=20.0,
                  watchdog=0.5, limits=None):
    """(Camera, PanTiltHead), neither opened yet; bad specs fail here, before anything moves (a camera file that
    is no video too).  ``dry_run`` None: the command has no --dry-run (calibrate), so the hints do not offer it."""
    from ..track.devices import open_head
    from ..track.devices.camera import Camera

    require_hardware(device, camera, dry_run)
    cam = Camera(camera, timeout_s=camera_timeout, warn=_warn)
    # the bytes of a dry run are its output; the line saying so is a status line (none with -q)
    head = open_head(device, protocol, baud=baud, address=address, dry_run=dry_run, say=lambda m: click.echo(m, err=True),
                     note=lambda m: say(m, err=True), mapping=mapping, rate_hz=command_rate, watchdog_s=watchdog, limits=limits,
                     warn=_warn)
    return cam, head


def check_box(box, shape, size: int = 84):
    """--box (X,Y,W,H) in camera pixels, refused (one line) when it is smaller than one of the policy's
    ``size`` x ``size`` view pixels, or misses the centred square the policy sees (overlaps it by less
    than one view pixel), with a warning when only part of it is inside (the tracker starts from that part)."""
    from ..track.devices.live import centre_square

    x0, y0, side = centre_square(shape)
    x, y, w, h = box
    inside = (max(x, x0), max(y, y0), min(x + w, x0 + side), min(y + h, y0 + side))
    where = (f"the policy sees the centred square x {x0}..{x0 + side}, y {y0}..{y0 + side} of the {shape[1]}x{shape[0]} "
             f"camera frame")
    view_px = side / size  # camera pixels in one view pixel: the tracker needs at least one
    if w < view_px or h < view_px:  # read as X,Y,W,H: 10,10,1,1 is a 1 x 1 box at (10, 10)
        least = math.ceil(view_px * 100) / 100
        raise InputError(f"--box {x:g},{y:g},{w:g},{h:g} is {w:g}x{h:g} camera pixels (X,Y,W,H), smaller than one pixel of "
                         f"the policy's {size}x{size} view, too small to track ({where}, resized to {size}x{size}: "
                         f"one view pixel is {view_px:.2f} camera pixels); give W and H of at least {least:g}")
    if inside[2] - inside[0] < view_px or inside[3] - inside[1] < view_px:
        raise InputError(f"--box {x:g},{y:g},{w:g},{h:g} is outside what the policy sees: {where}")
    if inside != (x, y, x + w, y + h):
        LOG.warning(f"--box {x:g},{y:g},{w:g},{h:g} is partly outside what the policy sees ({where}): "
                    "the tracker starts from the part inside")
    return box


MAY_BE_MOVING = "THE HEAD MAY STILL BE MOVING (it could not be told to stop)"  # one wording wherever a run ends so


def head_state(head) -> str:
    """What a run's last line says of the head: stopped, lost (it may still be moving), or never reached."""
    if head.failure is None and head.sent_count == 0:
        return "the head was not reached (nothing was sent)"
    return "the head is stopped" if head.stopped else MAY_BE_MOVING


def final_line(head, stats: str, error: BaseException | None = None) -> str:
    """The run's one last line: what ended it (the lost head first: it may still be moving), what the run did
    (``stats``) and whether the head took the final stop."""
    lost = head.failure
    if lost is not None:
        also = f"; also {error}" if error is not None and error is not lost and str(error) != str(lost) else ""
        return f"{lost}: {MAY_BE_MOVING}{also}; {stats}"
    return (f"{error}; " if error is not None else "") + f"{stats}; {head_state(head)}"


def run_device(*, policy, encoder, predictor, steps, out_dir, record, no_events, as_json=False, device, camera, protocol, baud,
               address, dry_run, camera_timeout, profile, invert_pan, invert_tilt, speed_scale, command_rate, watchdog, pan_range,
               tilt_range, box):
    """`ease track --device ...`: one closed loop on the camera and the head until --steps, the file's end or Ctrl-C.

    It ends with one line on stderr: how many steps, boundaries, frames and commands, and whether the head
    took the final stop -- on an error or a Ctrl-C that same line is the error's or the interrupt's, so the
    run's last word is always one line.  ``as_json``: one JSON object for the run on stdout at the end, also
    when the camera or the head cannot be opened (``ended_by`` "error", and ``error`` says why).  ``encoder``: a name,
    or a callable that gives it (the one a policy file was trained on, read inside the start-up's interrupt guard).

    Ctrl-C and SIGTERM (main() turns it into Ctrl-C) that come while a segment or a boundary is written are
    held until the next step: there the event pipeline closes what it holds, as when they come anywhere else."""
    pol = None
    events = not no_events
    perceiver = perception = None
    cam = head = recorder = writer = None
    size = 84
    counts = {"steps": 0, "boundaries": []}
    started = time.monotonic()
    later: list = []  # an interrupt held while a segment or a boundary was written, for the next step (common.deliver)

    def on_signal(sig):
        if sig.is_boundary:
            with interrupts_held(later):  # inside the pipeline's step: an interrupt here would lose the segment it closes
                counts["boundaries"].append(sig.index)
                click.echo(json.dumps({"boundary": sig.index, "time": round(sig.time, 3), "kind": sig.kind, "level": sig.level,
                                       "strength": None if sig.strength != sig.strength else round(sig.strength, 4)}))
                sys.stdout.flush()

    def stats() -> str:
        st = cam.stats() if cam is not None else {"frames": 0, "dropped": 0, "late": 0}
        sent, stops = (head.sent_count, head.watchdog_stops) if head is not None else (0, 0)
        from ..io.outputs import plural

        n_bounds = len(counts["boundaries"])
        found = f", {n_bounds} boundar{'y' if n_bounds == 1 else 'ies'}" if events else " (no events looked for)"
        return (f"{plural(counts['steps'], 'step')}{found}; camera: "
                f"{plural(st['frames'], 'frame')}, {st['dropped']} dropped, {st['late']} late; head: {plural(sent, 'command')} "
                f"{'logged (dry run)' if dry_run else 'sent'}, {plural(stops, 'watchdog stop')}")

    def run_record(ended_by: str) -> dict:  # --json: the run as one object, keys as the simulator's episode has them
        st = cam.stats() if cam is not None else {"frames": 0, "dropped": 0, "late": 0}
        seconds = time.monotonic() - started
        rec = {"policy": pol.name if pol is not None else policy, "camera": str(camera), "device": device, "protocol": protocol,
               "steps": counts["steps"],
               "boundaries": counts["boundaries"] if events else None, "steps_per_s": round(counts["steps"] / max(seconds, 1e-9), 2),
               "frames": st["frames"], "dropped": st["dropped"], "late": st["late"],
               "commands": head.sent_count if head is not None else 0, "dry_run": bool(dry_run),
               "watchdog_stops": head.watchdog_stops if head is not None else 0,
               "head_stopped": head.stopped if head is not None else False,
               "head_lost": head is not None and head.failure is not None, "ended_by": ended_by}
        return rec | ({"error": counts["error"]} if "error" in counts else {})

    def kept() -> str:
        what = ([f"{record} (the run so far)"] if recorder is not None else []) + \
               ([f"the segments so far ({writer.segments.rows}) and their keyframes in {out_dir}"]
                if writer is not None and writer.entries else [])
        return "; kept " + ", ".join(what) if what else ""

    try:  # the modules (torch: a second or two) and the policy load: a Ctrl-C here still gives --json its object
        from pathlib import Path

        from ..io.outputs import SummaryWriter, check_video_file, plural, prepare_folder, refuse_folder
        from ..track.devices import Mapping, Profile, check_address
        from ..track.devices.live import LiveEnv, box_to_view
        from ..track.devices.transport import check_port_exists
        from ..track.intrinsic import reading_of
        from ..track.loop import Perception, run_loop
        from ..track.overlay import RunRecorder
        from ..track.policies.trackers import TrackerStartError
        from .common import _known_errors
        from .track import build_perceiver, build_policy

        encoder = encoder() if callable(encoder) else encoder
        pol = build_policy(policy, encoder)
    except KeyboardInterrupt as e:
        if as_json:
            click.echo(json.dumps(run_record((e.args[0] if e.args else "ease: interrupted").removeprefix("ease: "))))
            sys.stdout.flush()
        raise
    if pol.needs_truth:
        raise InputError(f"policy {policy} steers from the simulator's truth: there is none on real hardware")
    if hasattr(pol, "init_box") and box is None:
        raise InputError(f"policy {policy} starts from the target's box: give --box X,Y,W,H in the first camera frame")
    if box is not None and not hasattr(pol, "init_box"):
        LOG.warning(f"--box is for the OpenCV tracker policies; policy {policy} finds its target itself and ignores it")
    check_address(protocol, address)  # bad input: refused before the run (no --json object, no --out folder)
    prof = Profile.load(profile) if profile else None
    if prof is not None and prof.protocol != protocol:
        LOG.warning(f"{profile} was measured over {prof.protocol}, this run speaks {protocol}")
    mapping = Mapping(prof, speed_scale, invert_pan, invert_tilt)
    limits = {k: v for k, v in (("pan", pan_range), ("tilt", tilt_range)) if v}
    distinct_files({"--out": out_dir, "--record": record},
                   {"--camera": camera if Path(str(camera)).is_file() else None, "--profile": profile, "--predictor": predictor})
    if record:
        refuse_folder(record, "run.mp4")
        check_video_file(record)
    if out_dir:
        prepare_folder(out_dir, typed=True)
    require_hardware(device, camera, dry_run)
    ended_by = "error"
    try:  # from the models' loading on: a Ctrl-C there still gives --json its object
        if not dry_run:
            check_port_exists(device)  # a mistyped port is said at once, not after the models load
        perceiver = build_perceiver(encoder, predictor) if (events or pol.needs_perception) else None  # before a file camera plays
        initial = getattr(pol, "predictor", None) if predictor is None else None
        perception = Perception(perceiver, initial) if perceiver is not None else None
        cam, head = open_hardware(device, camera, protocol, baud, address, dry_run, camera_timeout, mapping=mapping,
                                  command_rate=command_rate, watchdog=watchdog, limits=limits)
        if out_dir:  # segments.csv too, row by row, so a run ended by Ctrl-C or a lost camera keeps its segments
            writer = SummaryWriter(Path(out_dir), f"{camera} via {device}", segments=True)
        # the port first: a missing head fails before the camera is opened; a bar of steps on a terminal
        with progress("tracking", steps, interactive()) as advance, head, cam:
            counts["opened"] = True
            env = LiveEnv(cam, head, size)
            if box is not None and hasattr(pol, "init_box"):
                pol.init_box = box_to_view(check_box(box, cam.shape, size), cam.shape, size)
            fps = cam.fps  # the camera's own rate (a file's; a live camera's reported or measured): frame times, --record
            if record:
                recorder = RunRecorder(record, fps=fps, location=reading_of(pol))

            def loop():
                for step in run_loop(env, pol, perception, steps=steps, fps=fps, truth=False):
                    counts["steps"] = step.t + 1
                    advance()
                    if recorder:
                        recorder.add(step, None, camera)
                    yield step
                    deliver(later)  # between two steps: the pipeline keeps what it holds, as for any Ctrl-C

            if events and perception is not None:
                for seg in perceiver.run_observed((s.triple for s in loop()), str(camera), fps,
                                                  keep_keyframes=bool(out_dir), on_signal=on_signal):
                    if writer:
                        with interrupts_held(later):  # a segment's row, keyframe and index.html are written whole
                            writer.add(seg)
                deliver(later)  # held after the camera's last frame: everything is kept; it still ends the run
            else:
                for _ in loop():
                    pass
        if head.failure is not None:  # lost after the loop's last command: the run did not end well
            raise head.failure
        ended_by = "steps" if steps is not None and counts["steps"] >= steps else "the camera's end"
    except KeyboardInterrupt as e:  # Ctrl-C, or SIGTERM (common.sigterm_as_interrupt): the head has had its stop
        why = e.args[0] if e.args else "ease: interrupted"
        ended_by = why.removeprefix("ease: ")
        if not counts.get("opened"):
            raise
        raise KeyboardInterrupt(f"{why}; {final_line(head, stats())}{kept()}") from None
    except Exception as e:
        if isinstance(e, TrackerStartError) and box is not None:  # the box as the user gave it, then why it cannot start
            e.args = (f"--box {','.join(f'{v:g}' for v in box)}: {e}",)
        what = head.failure if head is not None and head.failure is not None else e  # the lost head first, as the last line
        counts["error"] = next((ln.strip() for ln in str(what).splitlines() if ln.strip()), type(what).__name__)
        said = counts.get("opened") and (counts["steps"] or not head.stopped)  # a bad --box needs no run summary
        if said and isinstance(e, _known_errors()):  # one line: the error, then what the run did
            e.args = (final_line(head, stats(), e) + kept(),)
        elif said and not quiet():  # an error said its own way (a disk full): the run's line before it
            click.echo(f"ease: {final_line(head, stats())}", err=True)
        raise
    finally:
        with interrupts_held([]):  # the last files are written whole; a repeat of the stop that ended the run is dropped
            if writer:
                writer.close()
            if recorder:
                recorder.close()
            seconds = time.monotonic() - started
            if counts["steps"]:
                LOG.info(f"{plural(counts['steps'], 'step')} in {seconds:.1f} s ({counts['steps'] / max(seconds, 1e-9):.1f}/s)")
            if as_json:  # what the run did, also when it ends by an error or Ctrl-C, or the camera could not be opened
                click.echo(json.dumps(run_record(ended_by)))
                sys.stdout.flush()
    if not quiet():
        click.echo(f"ease: {final_line(head, stats())}", err=True)


@click.command("calibrate")
@head_options(dry_run=False)
@click.option("-o", "--output", required=True, type=click.Path(), help="profile.json for `ease track --profile`.")
@click.option("--rates", default="0.1,0.25,0.5,0.75,1.0", show_default=True,
              help="Comma-separated speeds to drive, as fractions of the top speed.")
@click.option("--move-seconds", type=Finite(0.1, 10), default=0.5, show_default=True,
              help="How long each move lasts (each is driven one way, then back).")
@click.option("--axes", default="pan,tilt,zoom", show_default=True, help="Which axes to calibrate.")
@handle_errors
def track_calibrate(device, camera, protocol, baud, address, camera_timeout, output, rates, move_seconds, axes):
    """Measure the head's speed per command, dead band and latency; write a profile for `ease track --profile`.

    The head moves: give it room to turn about a view's width either way, and point the
    camera at a still, textured scene (phase correlation measures the background's shift).

    \b
    Examples:
      ease track calibrate --device /dev/ttyUSB0 --camera 0 -o head.json
      ease track --device /dev/ttyUSB0 --camera 0 --profile head.json --policy ease
    """
    from pathlib import Path

    from ..io.outputs import check_writable_file
    from ..track.devices import codec_for
    from ..track.devices.calibrate import CalibrationConfig, calibrate
    from ..track.devices.commands import AXES
    from .common import _known_errors

    check_writable_file(output, example="head.json")  # a folder is said to be one before its missing extension
    output_format(output, ("json",))
    try:
        rate_list = tuple(float(r) for r in rates.split(","))
    except ValueError:
        rate_list = ()
    if not rate_list or not all(0 < r <= 1 for r in rate_list):
        raise InputError(f"--rates {rates!r}: comma-separated numbers in (0, 1]")
    axis_list = tuple(a.strip() for a in axes.split(",") if a.strip())
    if not axis_list or any(a not in AXES for a in axis_list):
        raise InputError(f"--axes {axes!r}: a comma-separated choice of {', '.join(AXES)}")
    if Path(str(camera)).is_file():  # refused before the head moves: a recording cannot see it move
        raise InputError(f"--camera {camera}: calibration needs a live camera watching the head move, not a video file")
    if len(set(rate_list)) < 2:  # speed = gain x (rate - dead band): one point fits a line through the origin
        LOG.warning(f"--rates {rates}: one rate cannot tell the head's gain from its dead band; the dead band is taken as "
                    "0 (give two or more, e.g. --rates 0.25,1)")
    cam, head = open_hardware(device, camera, protocol, baud, address, None, camera_timeout, watchdog=max(1.0, move_seconds))
    cfg = CalibrationConfig(rates=rate_list, move_s=move_seconds, axes=axis_list)
    codec = codec_for(protocol)
    moves = sum(1 if codec.TOP[a] == 1 else len(rate_list) for a in axis_list)  # one step per speed measured, both ways
    unwritten = f"no profile written to {output}"
    try:
        with progress("calibrating", moves, interactive()) as advance, head, cam:  # the port first, as `ease track`
            def on_move(axis, rate, speed):
                LOG.info(f"{axis} at {rate:.2f}: {speed:.3f}/s")
                advance(rate=f"{axis} {rate:.2f}")

            profile = calibrate(cam, head, codec, cfg, on_move=on_move)
    except KeyboardInterrupt as e:  # the head has had its stop (on the way out of the block): say whether it took it
        why = e.args[0] if e.args else "ease: interrupted"
        raise KeyboardInterrupt(f"{why}; {head_state(head)}; {unwritten}: a partial calibration is not a profile") from None
    except Exception as e:  # a lost camera or head: one line, the lost head first (it may still be moving)
        if isinstance(e, _known_errors()):
            e.args = (final_line(head, unwritten, e),)
        raise
    profile.save(output)
    for axis, fit in profile.axes.items():
        unit = "log-scale/s" if axis == "zoom" else "views/s"
        say(f"{axis}: {fit.gain:.3f} {unit} per unit rate above a dead band of {fit.dead_band:.2f}, latency "
            f"{fit.latency_s * 1000:.0f} ms" + (", reversed" if fit.sign < 0 else ""))
    for note in profile.notes:
        LOG.warning(note)
    say(f"{output}: use it with `ease track --device {device} --camera {camera} --profile {output}`")


@click.command("serve")
@click.argument("env")
@click.option("--protocol", type=click.Choice(PROTOCOL_NAMES), default="pelco-d", show_default=True, help="What the simulated head speaks.")
@click.option("--address", type=click.IntRange(0, 255), default=None, help="The simulated head's address [1].")
@click.option("--seed", type=SEED, default=10_000, show_default=True, help="Episode seed.")
@click.option("--steps", type=click.IntRange(1, None), default=500, show_default=True, help="World steps of the episode; then the world holds still.")
@click.option("--fps", type=Finite(1, 100), default=25.0, show_default=True, help="World steps (and frames) per second.")
@click.option("--size", type=click.IntRange(32, 1024), default=84, show_default=True, help="Side of the served view in pixels.")
@click.option("--head-gain", type=Finite(0.1, 5), default=1.0, show_default=True,
              help="The head's speed per command rate, as a multiple of the simulator's.")
@click.option("--head-dead-band", type=Finite(0, 0.9), default=0.0, show_default=True,
              help="Command rates below this do not move the head.")
@click.option("--head-delay", type=click.IntRange(0, 100), default=0, show_default=True, help="Steps before a command takes effect.")
@click.option("--head-reversed-pan", is_flag=True, help="The head pans against the command (mounted upside down, swapped wires).")
@click.option("--port", type=click.IntRange(0, 65535), default=0, show_default=True, help="HTTP port of the MJPEG stream [0: any free one].")
@click.option("--stream-steps", type=click.IntRange(1, None), default=None,
              help="Cut the video stream after this many steps (to test camera loss).")
@click.option("--linger", type=Finite(0, None), default=10.0, show_default=True,
              help="After the episode, wait this long for the controller to close the port.")
@click.option("--wait", type=Finite(0, None), default=600.0, show_default=True,
              help="Give up when no controller has opened the port within this many seconds [0: wait for ever].")
@click.option("--report", type=click.Path(), help="Also write the final report (JSON) to this file.")
@handle_errors
def sim_serve(env, protocol, address, seed, steps, fps, size, head_gain, head_dead_band, head_delay, head_reversed_pan, port, stream_steps,
              linger, wait, report):
    """Pose as hardware: a serial pan/tilt head on a pseudo-terminal and its camera as MJPEG over HTTP.

    Prints one JSON line with the port (`pty`), the stream (`camera`) and the target's first
    box, then runs until the controller closes the port; then one JSON line of what it saw:
    AR, the share of steps with the target in view, the good and bad frames on the line (the
    first 10 bad ones with why), the last command.

    \b
    Example:
      ease sim serve Room --protocol pelco-d &
      ease track --device /dev/pts/3 --camera http://127.0.0.1:40123/stream.mjpg --policy ease
    """
    from ..io.outputs import check_writable_file
    from ..track.devices import head_address
    from ..track.devices.server import HilServer, SimHead

    if report:
        check_writable_file(report, example="report.json")
        output_format(report, ("json",), "--report")
    address = head_address(protocol, address)  # as `ease track --device` checks it
    server = HilServer(env_id(env), protocol, seed=seed, fps=fps, size=size, steps=steps, address=address, port=port,
                       head=SimHead(head_gain, head_dead_band, head_delay, head_reversed_pan), stream_steps=stream_steps, linger_s=linger,
                       wait_s=wait)
    server.start()
    click.echo(json.dumps(server.banner()))
    sys.stdout.flush()
    result = server.run()  # SIGTERM stops it as Ctrl-C does (common.sigterm_as_interrupt)
    if result.get("ended_by") == "interrupted" and by_sigterm(getattr(server, "interrupt", None)):
        result["ended_by"] = "terminated"  # as `ease track --device` tells the two apart
    line = json.dumps(result)
    if report:
        with open(report, "w") as fh:
            fh.write(line + "\n")
    click.echo(line)
    if str(result.get("ended_by", "")).startswith("no controller"):  # the report is out; a script must see it failed
        fail(f"no controller opened {server.pty_path} within {wait:g} s (--wait): nothing was tracked", 1)
    if result.get("ended_by") in ("interrupted", "terminated"):  # the report is out; the exit status says how it ended (130)
        raise KeyboardInterrupt("ease: interrupted; the report above" + (f" and in {report}" if report else "") + " covers the run so far") \
            from getattr(server, "interrupt", None)  # common.stop_message reads "terminated" for a SIGTERM from it

