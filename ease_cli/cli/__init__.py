"""`ease`: thin click commands that parse options, call the core and write outputs.

One module per command group: ``perceive`` (segment, split, summarize, features and the
perception options they share), ``train``, ``score``, ``sim``, ``track`` (and ``hardware``:
the serial head, calibration, the rig), ``batch``, ``config``; error handling, progress
and the output-format check in ``common``.  This module: the group, ``demo``, ``main()``.
"""

from __future__ import annotations

import sys
from pathlib import Path

import click

from .. import __version__
from .common import (
    EVERY_COMMAND_OPTIONS,
    add_verbosity_options,
    fail,
    handle_errors,
    opencv_clash,
    refuse_repeated_options,
    sigterm_as_interrupt,
    stop_at_once_from_now,
)
from .perceive import features, segment, split, summarize
from .score import score
from .sim import sim
from .track import track
from .train import train


def _config_file(ctx: click.Context, _param, value):
    """--config or $EASE_CONFIG; a folder is refused naming the one of the two it came from."""
    if value is not None and Path(value).is_dir():
        source = ctx.get_parameter_source("config_path")
        where = "$EASE_CONFIG" if source == click.core.ParameterSource.ENVIRONMENT else "--config"
        raise click.UsageError(f"{where} {value}: a folder, not a TOML file of options", ctx)
    return value


# ---------------------------------------------------------------- commands

@click.group(context_settings={"help_option_names": ["-h", "--help"]})
@click.version_option(__version__, prog_name="ease")
@click.option("--config", "config_path", type=click.Path(), envvar="EASE_CONFIG", callback=_config_file,
              help="TOML file of default options per command [$EASE_CONFIG, else ./ease.toml if there is one].")
@click.pass_context
def cli(ctx, config_path):
    """EASE: self-supervised event perception in video.

    A predictor learns the dynamics of what it sees; its prediction error tells where
    events begin and end and which frame best sums each one up.

    \b
    Examples:
      ease demo                                  try it on the bundled clip
      ease segment talk.mp4 -o events.csv        event boundaries, one row per segment
      ease summarize talk.mp4 -o keyframes/      one keyframe per event
      ease track --sim Room --policy ease        a camera that follows its own surprise
    """
    from .config import DEFAULT_FILE, ConfigError, load_config

    path = config_path or (DEFAULT_FILE if Path(DEFAULT_FILE).is_file() else None)
    if path:
        origins: dict = {}
        try:
            ctx.default_map = load_config(path, cli, origins)
        except ConfigError as e:
            fail(str(e))
        ctx.meta["ease.config"] = (str(path), origins)  # for common.from_config: where a value the user never typed came from


@cli.command()
@click.option("-o", "--output", "--out", "out_dir", type=click.Path(file_okay=False), default="ease-demo", show_default=True,
              help="Folder for a copy of the demo clip and its truth, the segments, plot and keyframes.")
@click.option("--encoder", type=click.Choice(["lite0", "tiny"]), default="lite0", show_default=True,
              help="Visual encoder: lite0 (EfficientNet-Lite0, ImageNet weights shipped) or tiny (untrained, for tests).")
@handle_errors
def demo(out_dir, encoder):
    """Run segment, summarize and score on the bundled example.

    \b
    Example:
      ease demo --out ease-demo/
    """
    from ..demo import run_demo

    run_demo(out_dir, encoder)


for command in (segment, split, summarize, features, train, score, sim, track):
    cli.add_command(command)
add_verbosity_options(cli)  # -q / -v on every command
refuse_repeated_options(cli)


def main():
    """Entry point: click usage errors become one line on stderr and exit 2; SIGTERM is Ctrl-C (exit 130)."""
    clash = opencv_clash()
    if clash:
        click.echo(f"warning: {clash}", err=True)
    try:
        with sigterm_as_interrupt():  # SIGTERM is Ctrl-C for every command, from start to exit
            cli.main(standalone_mode=False)
    except click.exceptions.NoArgsIsHelpError as e:
        click.echo(e.ctx.get_help() if e.ctx else str(e))
        sys.exit(2)
    except click.NoSuchOption as e:
        early = _before_the_command(e) or _named_otherwise(e)
        fail(early or f"{e.format_message()} (see `{e.ctx.command_path if e.ctx else 'ease'} --help`)")
    except click.UsageError as e:
        cmd = e.ctx.command_path if e.ctx else "ease"
        if cmd == "ease" and len(sys.argv) > 1 and sys.argv[1] in cli.commands:  # an option's missing value: the parser's
            cmd = f"ease {sys.argv[1]}"  # context is the group's, the option the subcommand's
        fail(f"{e.format_message()} (see `{cmd} --help`)")
    except click.exceptions.Abort:
        click.echo("ease: interrupted", err=True)
        sys.exit(130)
    except click.ClickException as e:
        fail(e.format_message())
    except click.exceptions.Exit as e:
        sys.exit(e.exit_code)
    finally:
        stop_at_once_from_now()


def _before_the_command(e: click.NoSuchOption) -> str | None:
    """`ease -q segment v.mp4`, `ease sim -q render ...`: say where -q goes rather than that it does not exist."""
    group = e.ctx.command if e.ctx else None
    if not isinstance(group, click.Group) or e.option_name not in EVERY_COMMAND_OPTIONS:
        return None
    path, cmd = e.ctx.command_path, group  # down to the command that runs: `ease -q sim list` -> `ease sim list -q`
    for arg in sys.argv[1:]:
        if isinstance(cmd, click.Group) and arg in cmd.commands:
            path, cmd = f"{path} {arg}", cmd.commands[arg]
    runs = not isinstance(cmd, click.Group) or cmd.invoke_without_command
    where = path if runs else f"{path} COMMAND"
    return f"{e.option_name} goes after the command's name: `{where} {e.option_name} ...` (see `{path} --help`)"


# options a neighbouring command has under another name: (the command's path, the option typed) -> what it takes
NAMED_OTHERWISE = {("track eval", "--sim"): "--envs Room,City,UrbanCity (several layouts, comma-separated)"}


def _named_otherwise(e: click.NoSuchOption) -> str | None:
    """`ease track eval --sim Room`: click's guess (--csv) misleads; say the option that does it here.  And the group's
    --config after a command's name: say where it goes."""
    names, ctx = [], e.ctx
    while ctx is not None and ctx.parent is not None:  # the subcommands' names, below the program's (ease, python -m ease_cli)
        names.insert(0, ctx.info_name)
        ctx = ctx.parent
    if e.option_name == "--config" and names:  # the group's option, given after a command's name
        return f"--config goes before the command's name: `ease --config FILE {' '.join(names)} ...` (see `ease --help`)"
    takes = NAMED_OTHERWISE.get((" ".join(names), e.option_name))
    return f"No such option: {e.option_name}: `ease {' '.join(names)}` takes {takes} (see `{e.ctx.command_path} --help`)" \
        if takes else None


if __name__ == "__main__":
    main()
