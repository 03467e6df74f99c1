"""Options used on every run, from a TOML file: ``ease --config FILE``, ``$EASE_CONFIG``, or ``./ease.toml``.

Keys are option names as typed on the command line, without the dashes (``min-length``,
``level``, ``json``); a table per command (``[segment]``, ``[track.eval]``) sets that
command's defaults, and top-level keys set the option on every command that has it::

    encoder = "lite0"        # every command with --encoder

    [segment]
    level = "medium"
    min-length = "0.6s"
    export = ["edl"]

    [track.eval]
    episodes = 20

What is given on the command line wins over the file.  An unknown command or option is
an error, so a typo never passes silently.  A value from the file that a command refuses
later (``export`` in a batch) is named as set there: ``common.from_config``.
"""

from __future__ import annotations

from pathlib import Path

import click
import tomllib

from ..errors import EaseError

DEFAULT_FILE = "ease.toml"


class ConfigError(EaseError):
    pass


def _names(cmd: click.Command) -> dict[str, click.Option]:
    """Option spellings (without dashes, both - and _) -> the option."""
    out = {}
    for p in cmd.params:
        if isinstance(p, click.Option):
            for opt in p.opts:
                key = opt.lstrip("-")
                out[key] = out[key.replace("-", "_")] = p
    return out


def _checked(cmd: click.Command, opt: click.Option, key: str, value, where: str):
    """The value as the command line would take it: converted and checked by the option's own type and callback."""
    ctx = click.Context(cmd)
    at = f"{where} {key} = {value!r}"
    if opt.multiple and isinstance(value, str):
        value = [value]  # export = "edl,otio" as on the command line
    if opt.is_flag and not isinstance(value, bool):
        raise ConfigError(f"{at}: true or false")  # click would take 1, 0 or "yes" each its own way
    if isinstance(value, list) and not opt.multiple:
        if not all(isinstance(v, str) for v in value):
            raise ConfigError(f"{at}: one value, not a list")
        value = ",".join(value)  # kinds = ["cut", "drop"] as --kinds cut,drop
    if isinstance(value, dict):
        raise ConfigError(f"{at}: one value, not a table")
    if isinstance(opt.type, click.types.IntParamType) and isinstance(value, float) and not value.is_integer():
        raise ConfigError(f"{at}: a whole number")  # click would round 1.5 down silently
    if isinstance(opt.type, click.Path) and not isinstance(value, str):
        raise ConfigError(f"{at}: a path, as a string")
    try:
        converted = opt.type_cast_value(ctx, value)
        if opt.callback is not None and opt.expose_value:  # the parsing callbacks; not -q/-v/--threads, which act
            opt.callback(ctx, opt, converted)
    except click.ClickException as e:
        raise ConfigError(f"{at}: {e.format_message()}") from None
    except (EaseError, TypeError, ValueError, OverflowError) as e:  # a callback's own check, or a value of the wrong kind
        raise ConfigError(f"{at}: {e}") from None
    return value


def _command_defaults(cmd: click.Command, table: dict, where: str, shared: dict, origins: dict) -> dict:
    names = _names(cmd)
    out = {}
    for k, v in shared.items():
        if k in names:
            out[names[k].name] = _checked(cmd, names[k], k, v, "(top level)")
            origins[(where, names[k].name)] = f"(top level) {k}"
    for key, value in table.items():
        if isinstance(cmd, click.Group) and isinstance(value, dict):
            if key not in cmd.commands:
                raise ConfigError(f"[{where}.{key}]: no such command (see `ease {where.replace('.', ' ')} --help`)")
            out[key] = _command_defaults(cmd.commands[key], value, f"{where}.{key}", shared, origins)
        elif key in names:
            out[names[key].name] = _checked(cmd, names[key], key, value, f"[{where}]")
            origins[(where, names[key].name)] = f"[{where}] {key}"
        else:
            raise ConfigError(f"[{where}] has no option --{key} (see `ease {where.replace('.', ' ')} --help`)")
    if isinstance(cmd, click.Group):  # shared keys reach the group's commands with no table of their own
        for name, sub in cmd.commands.items():
            if name not in out:  # not setdefault: building the defaults would record their origins over the table's
                out[name] = _command_defaults(sub, {}, f"{where}.{name}", shared, origins)
    return out


def load_config(path: str | Path, group: click.Group, origins: dict | None = None) -> dict:
    """The file as click's ``default_map`` for ``group``.

    ``origins``: filled with where each value was set, {(command, option's parameter name):
    "[segment] export" or "(top level) encoder"}, the command dotted as its table ("track.eval"),
    so a later error about a value the user never typed can name the file, the table and the key."""
    origins = {} if origins is None else origins
    path = Path(path)
    try:
        data = tomllib.loads(path.read_text())
    except FileNotFoundError:
        raise ConfigError(f"config file not found: {path}") from None
    except (OSError, UnicodeDecodeError) as e:
        raise ConfigError(f"{path}: cannot read the config file ({e.__class__.__name__})") from None
    except tomllib.TOMLDecodeError as e:
        raise ConfigError(f"{path}: not valid TOML ({e})") from None
    shared = {k: v for k, v in data.items() if not isinstance(v, dict)}
    known = set().union(*(_names(c) for c in group.commands.values() if not isinstance(c, click.Group)))
    for key in shared:
        if key not in known:
            raise ConfigError(f"{path}: no command has an option --{key}")
    out = {}
    for name, cmd in group.commands.items():
        table = data.get(name, {})
        try:
            out[name] = _command_defaults(cmd, table if isinstance(table, dict) else {}, name, shared, origins)
        except ConfigError as e:
            raise ConfigError(f"{path}: {e}") from None
    for name in data:
        if isinstance(data[name], dict) and name not in group.commands:
            raise ConfigError(f"{path}: [{name}]: no such command (see `ease --help`)")
    return out
