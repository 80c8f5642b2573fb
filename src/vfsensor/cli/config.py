"""``--config FILE.toml`` for every command, and ``vfsensor config --print-defaults``.

A configuration file holds command-line options as TOML keys, named as the options without
their dashes (``gain``, ``residual-std``, ``contact``, ...). Top-level keys apply to every
command that has the option; a table named after a command applies to it alone::

    robot = "lwr4"
    gain = "100"

    [estimate]
    contact = ["4:-0.54,-0.14,0.33"]
    tare = 0.5

The keys become options placed before those of the command line, so the command line wins
(a repeatable option such as ``contact`` adds to the file's). Unknown keys are an error.
"""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

from vfsensor.errors import InputError


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("config", help="print a complete, commented configuration file",
                       description="Prints every option of every command as a commented TOML configuration "
                                   "file, with its default, for use with --config FILE.")
    p.add_argument("--print-defaults", action="store_true", required=True,
                   help="print the configuration file with every default")
    p.set_defaults(run=lambda args: print(defaults_toml(args.parser)))


def split_config(argv: list[str]) -> tuple[str | None, list[str]]:
    """(the --config file or None, argv without it)."""
    rest, path = [], None
    it = iter(argv)
    for token in it:
        if token == "--config":
            path = next(it, None)
            if path is None:
                raise InputError("--config needs a file name")
        elif token.startswith("--config="):
            path = token.split("=", 1)[1]
        else:
            rest.append(token)
    return path, rest


def _options(parser: argparse.ArgumentParser) -> dict[str, argparse.Action]:
    """A command's options by TOML key (the long option without dashes)."""
    out = {}
    for action in parser._actions:
        longs = [s for s in action.option_strings if s.startswith("--")]
        if longs and not isinstance(action, argparse._HelpAction):
            out[longs[0][2:]] = action
    return out


def commands(parser: argparse.ArgumentParser) -> dict[str, argparse.ArgumentParser]:
    """The subcommand parsers by name."""
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            return dict(action.choices)
    return {}


def config_arguments(path: str, parser: argparse.ArgumentParser, command: str) -> list[str]:
    """The options a configuration file gives ``command``, as command-line tokens."""
    from vfsensor.io.toml import read_toml  # imported here: most runs have no configuration file

    file = Path(path)
    data = read_toml(file, "configuration")
    subs = commands(parser)
    known = {name: _options(p) for name, p in subs.items()}
    everywhere = set().union(*known.values())
    unknown = [k for k, v in data.items() if not isinstance(v, dict) and k not in everywhere]
    unknown += [f"[{k}]" for k, v in data.items() if isinstance(v, dict) and k not in subs]
    section = data.get(command, {}) if isinstance(data.get(command, {}), dict) else {}
    unknown += [f"[{command}] {k}" for k in section if k not in known.get(command, {})]
    if unknown:
        raise InputError(f"{file}: unknown keys {', '.join(unknown)}; valid keys are the long options of the "
                         "commands without their dashes (see 'vfsensor config --print-defaults')")
    values = {k: v for k, v in data.items() if not isinstance(v, dict) and k in known.get(command, {})}
    values |= section
    tokens: list[str] = []
    for key, value in values.items():
        action = known[command][key]
        option = f"--{key}"
        if action.nargs == 0:  # a flag
            if not isinstance(value, bool):
                raise InputError(f"{file}: {key} is a flag: true or false, got {value!r}")
            tokens += [option] if value else []
            continue
        items = value if isinstance(value, list) else [value]
        if len(items) > 1 and not _repeatable(action):
            raise InputError(f"{file}: {key} takes one value, got {value!r}")
        for item in items:
            if isinstance(item, (dict, list)):
                raise InputError(f"{file}: {key} takes numbers or text, got {item!r}")
            text = str(item).lower() if isinstance(item, bool) else str(item)
            _check_value(file, key, action, text)
            tokens += [option, text]
    return tokens


def _check_value(file: Path, key: str, action: argparse.Action, text: str) -> None:
    """InputError naming the file if argparse would refuse ``text`` for ``action`` (it would
    blame the command line's option)."""
    if action.choices is not None and text not in action.choices:
        raise InputError(f"{file}: {key} = {text!r} is not one of {', '.join(map(str, action.choices))}")
    if callable(action.type):
        try:
            action.type(text)
        except (TypeError, ValueError, argparse.ArgumentTypeError) as exc:
            raise InputError(f"{file}: {key} = {text!r} is not a valid value ({exc})") from None


def defaults_toml(parser: argparse.ArgumentParser) -> str:
    """Every command's options with their defaults, as a commented TOML file."""
    lines = ["# vfsensor configuration: every option of every command with its default.",
             "# Use with: vfsensor --config FILE.toml COMMAND ...; the command line wins.",
             "# Top-level keys apply to every command that has the option; a [command] table to it alone.", ""]
    for name, sub in commands(parser).items():
        if name == "config":
            continue
        lines.append(f"[{name}]")
        for key, action in _options(sub).items():
            if key == "config":
                continue
            help_text = (action.help or "").replace("\n", " ")
            lines.append(f"# {help_text}")
            default = action.default
            if action.nargs == 0:
                lines.append(f"# {key} = {str(bool(default)).lower()}")
            elif _repeatable(action):
                lines.append(f"# {key} = []")
            elif default is None:
                lines.append(f"# {key} = ")
            else:
                text = getattr(default, "name", default)  # a robot source shows its name
                lines.append(f"# {key} = {_toml(text)}")
        lines.append("")
    return "\n".join(lines)


def _repeatable(action: argparse.Action) -> bool:
    return isinstance(action, argparse._AppendAction) or isinstance(action.default, list)


def _toml(value: Any) -> str:
    if isinstance(value, bool):
        return str(value).lower()
    if isinstance(value, (int, float)):
        return repr(value)
    return '"' + str(value).replace("\\", "\\\\").replace('"', '\\"') + '"'
