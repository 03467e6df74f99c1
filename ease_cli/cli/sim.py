"""`ease sim`: the built-in PanCrop simulator (list, render, play; serve lives with the hardware)."""

from __future__ import annotations

from pathlib import Path

import click

from .common import InputError, apply_options, distinct_files, env_id, handle_errors, interactive, progress, say
from .hardware import SEED, sim_serve


@click.group()
def sim():
    """The built-in PanCrop simulator: a pan/tilt/zoom camera over a 2-D scene.

    \b
    Examples:
      ease sim list
      ease sim render City-L2 -o city.mp4 --steps 250
      ease sim play Room --policy follow -o run.mp4    an agent's run, recorded
      ease sim serve Room --protocol pelco-d           pose as a serial pan/tilt head and its camera
    """


@sim.command("list")
def sim_list():
    """Name the environments and their levels.

    \b
    Example:
      ease sim list
    """
    from ..track import ENV_IDS
    from ..track.world import LAYOUTS, LEVELS

    for name, lay in LAYOUTS.items():
        click.echo(f"{name:10s} {'outdoor' if lay.outdoor else 'indoor '}  props {lay.props:2d}, distractors {lay.distractors}"
                   f" ({lay.lookalikes} dressed like the target)")
    for i, lev in enumerate(LEVELS):
        click.echo(f"L{i}: appearance {'random' if lev.appearance else 'fixed '}, lighting {'drifts' if lev.lighting else 'fixed '}, "
                   f"textures {'random' if lev.textures else 'layout'}, target speed x{lev.motion:g}, noise {lev.noise:g}")
    click.echo("ids: " + ", ".join(ENV_IDS))


def view_options(fn):
    """--size and --scene: what render and play draw the world with."""
    return apply_options(fn, [
        click.option("--size", type=click.IntRange(32, 1024), default=224, show_default=True, help="View side in pixels."),
        click.option("--scene", type=click.Path(dir_okay=False, exists=True), help="Your own image or video as the backdrop."),
    ])


@sim.command("render")
@click.argument("env")
@click.option("--seed", type=SEED, default=0, show_default=True,
              help="Scene and script seed: the same seed renders the same clip.")
@click.option("--steps", type=click.IntRange(2, None), default=500, show_default=True,
              help="Frames to render (25 per second).")
@click.option("-o", "--output", required=True, type=click.Path(), help="clip.mp4 (truth goes to clip.gt.csv)")
@click.option("--camera", type=click.Choice(["fixed", "scripted", "follow"]), default="follow", show_default=True,
              help="fixed: never moves; scripted: pans on a schedule; follow: keeps the target in view (from the truth).")
@view_options
@handle_errors
def sim_render(env, seed, steps, output, camera, size, scene):
    """Write a clip and its true event boundaries, for `ease segment` and `ease score`.

    ENV: Room, City or UrbanCity, with a level L0-L4 (Room = Room-L0; see `ease sim list`).

    The truth is what the camera sees (the benchmark's): the target's action while it is in
    view, `absent` while it is not; a boundary wherever that changes, leaving and entering the
    view included: -o clip.mp4 writes them to clip.gt.csv, and the labelled segments to clip.segments.csv.

    \b
    Example:
      ease sim render City-L2 --seed 3 -o city.mp4 && ease segment city.mp4 -o s.csv && ease score s.csv --gt city.gt.csv
    """
    from ..io.outputs import check_video_file
    from ..track.recording import render_clip

    check_video_file(output, "clip.mp4")
    _refuse_others_truth(output)
    distinct_files({"-o/--output": output, "the truth": Path(output).with_suffix(".gt.csv"),
                    "the labelled truth": Path(output).with_suffix(".segments.csv")}, {"--scene": scene})
    segments = Path(output).with_suffix(".segments.csv")
    written = {"frames": 0}  # what the clip holds so far: its truth is cut to it
    try:
        with progress("rendering", steps, interactive()) as advance:
            truth = render_clip(env_id(env), seed, steps, output, camera, size, scene, on_step=lambda t: advance(1),
                                written=written)
    except KeyboardInterrupt:
        n = written["frames"]
        if not n:
            raise KeyboardInterrupt("ease: interrupted before the first frame; nothing kept") from None
        raise KeyboardInterrupt(f"ease: interrupted; kept {output} ({n} of {steps} frames) and its truth cut to those frames: "
                                f"{Path(output).with_suffix('.gt.csv')}, {segments}") from None
    say(f"{output}: {steps} frames; true boundaries in {truth}, labelled actions in {Path(output).with_suffix('.segments.csv')}")


def _refuse_others_truth(output) -> None:
    """-o r.avi beside an r.gt.csv that r.mp4's render wrote: writing the truth there would silently leave r.mp4
    without its own (the truth names its video, and `ease score` matches by it)."""
    import csv

    for truth in (Path(output).with_suffix(".gt.csv"), Path(output).with_suffix(".segments.csv")):
        try:
            with open(truth, newline="") as fh:
                named = next(csv.DictReader(fh), {}).get("video")
        except (OSError, UnicodeDecodeError, csv.Error):
            continue
        if named and named != Path(output).name:
            raise InputError(f"{output}: {truth} holds the truth of {named}; give -o another name, or delete {truth} first")


@sim.command("play")
@click.argument("env")
@click.option("--policy", type=click.Choice(["random", "follow"], case_sensitive=False), default="follow", show_default=True,
              help="Who moves the camera: random actions, or follow: keeps the target in view (from the truth, as "
                   "`ease sim render --camera follow`).")
@click.option("-o", "--output", required=True, type=click.Path(),
              help="The agent's view beside the whole scene, as a video (.mp4, .avi, .mkv, .mov or .m4v).")
@click.option("--seed", type=SEED, default=0, show_default=True,
              help="Episode seed.")
@click.option("--steps", type=click.IntRange(1, None), default=500, show_default=True,
              help="Steps to play (25 per second); the episode ends sooner if the target is lost.")
@view_options
@handle_errors
def sim_play(env, policy, output, seed, steps, size, scene):
    """Record what the agent sees beside an overview of the scene (view, target, reward).

    \b
    Example:
      ease sim play UrbanCity --policy random -o run.mp4
    """
    from ..io.outputs import check_video_file
    from ..track.recording import play

    check_video_file(output)
    distinct_files({"-o/--output": output}, {"--scene": scene})
    try:
        with progress("playing", steps, interactive()) as advance:
            stats = play(env_id(env), policy, output, seed, steps, size, scene, on_step=lambda t: advance(1))
    except KeyboardInterrupt:
        kept = f"; kept {output} (the steps played so far)" if Path(output).is_file() else ""
        raise KeyboardInterrupt(f"ease: interrupted{kept}") from None
    end = "target lost" if stats["terminated"] else "the steps asked"
    say(f"{output}: {stats['steps']} steps, return {stats['return']:+.1f} ({end})")


sim.add_command(sim_serve)
