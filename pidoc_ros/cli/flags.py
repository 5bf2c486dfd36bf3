"""Command-line flags made from settings: the name with dashes, the setting's default, rule
and help, so that no command retypes them."""
from __future__ import annotations

import argparse
import math

from pidoc_ros.core.settings import Setting


def flag(setting: Setting) -> str:
    return "--" + setting.name.replace("_", "-")


def add_setting_flags(parser, settings: list[Setting], defaults: dict | None = None) -> None:
    """One flag per setting; `defaults` overrides a default where a command has its own."""
    for setting in settings:
        default = (defaults or {}).get(setting.name, setting.default)
        help_text = f"{setting.help} (default: {_shown(default)})"
        if setting.kind is bool:
            parser.add_argument(flag(setting), action=argparse.BooleanOptionalAction,
                                default=default, help=setting.help)
        elif setting.choices is not None:
            parser.add_argument(flag(setting), choices=setting.choices, default=default,
                                help=help_text)
        else:
            parser.add_argument(flag(setting), type=setting.kind, default=default,
                                metavar={int: "N", float: "X"}.get(setting.kind, "TEXT"),
                                help=help_text)


def check_setting_flags(parser: argparse.ArgumentParser, args: argparse.Namespace,
                        settings: list[Setting]) -> None:
    """Refuse a value that breaks its setting's rule, as the flag's own error."""
    for setting in settings:
        problem = setting.problem(getattr(args, setting.name))
        if problem is not None:
            parser.error(f"{flag(setting)} {problem}")


def _shown(value) -> str:
    return f"{value:g}" if isinstance(value, float) and math.isfinite(value) else str(value)
