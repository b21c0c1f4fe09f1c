"""A command line whose options may take their default from the environment.

Each environment variable is declared once, on its option (``parser.option(..., env=NAME)``) or
alone when it has no option (``parser.env_only``, e.g. a token that must not show in ``ps``);
``--help`` shows every option's default and variable and lists the variables at the end. A bad
value from the environment is a usage error that names the variable, like a bad flag.
"""

from __future__ import annotations

import argparse
import os
import sys
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any, NoReturn

from ephe.contract.exits import EXIT_USAGE


class FromEnv(str):
    """A default read from the environment: its variable is named if it does not parse."""

    env: str = ""


@dataclass(frozen=True)
class EnvVar:
    name: str
    help: str
    flag: str | None = None  # the option it is the default of; None: read only from there


def _converter(
    convert: Callable[[str], Any], what: str, choices: Sequence[str] | None
) -> Callable[[str], Any]:
    """``convert`` with argparse's error message, naming the variable a bad default came from."""

    def parse(text: str) -> Any:
        origin = repr(text)
        if isinstance(text, FromEnv):
            origin = f"{text.env}={text!r} (from the environment)"
        try:
            value = convert(text)
        except (TypeError, ValueError):
            raise argparse.ArgumentTypeError(f"{origin} is not {what}") from None
        if choices is not None and value not in choices:
            raise argparse.ArgumentTypeError(f"{origin} is not one of {', '.join(choices)}")
        return value

    parse.__name__ = what
    return parse


class _ReplaceAppend(argparse.Action):
    """``append`` whose first use on the command line replaces the environment's list."""

    def __call__(self, parser: Any, namespace: Any, values: Any, option: Any = None) -> None:
        current = getattr(namespace, self.dest)
        items = [] if current is self.default or current is None else list(current)
        setattr(namespace, self.dest, [*items, values])


WHAT: dict[Callable[[str], Any], str] = {int: "an integer", float: "a number", str: "a string"}


def shown(default: Any) -> str:
    """A default as --help shows it (``%`` escaped for argparse's formatting)."""
    if isinstance(default, list | tuple):
        text = " ".join(map(str, default))
    elif isinstance(default, float):
        text = f"{default:g}"
    else:
        text = str(default)
    return text.replace("%", "%%")


def says_default(text: str) -> bool:
    return any(s in text for s in ("(default", "; default", "default:"))


class _Formatter(argparse.HelpFormatter):
    """Every option's default in its help, unless the help already says it."""

    def _get_help_string(self, action: argparse.Action) -> str | None:
        text = action.help or ""
        default = action.default
        if (
            says_default(text)
            or not action.option_strings
            or action.nargs == 0
            or default is None
            or default is argparse.SUPPRESS
            or default in ([], ())
        ):
            return text
        return f"{text} (default {shown(default)})"


class Parser(argparse.ArgumentParser):
    """argparse with environment defaults, a one-line usage error and :data:`EXIT_USAGE`."""

    def __init__(self, *args: Any, environ: Mapping[str, str] | None = None, **kw: Any) -> None:
        kw.setdefault("formatter_class", _Formatter)
        super().__init__(*args, **kw)
        self.environ = os.environ if environ is None else environ
        self.env_vars: list[EnvVar] = []

    def option(
        self,
        *flags: str,
        env: str | None = None,
        default: Any = None,
        type: Callable[[str], Any] = str,
        choices: Sequence[str] | None = None,
        help: str,
        append: bool = False,
        **kw: Any,
    ) -> argparse.Action:
        """An option; with ``env`` its default is that variable's value when it is set.

        ``append`` options repeat; their variable holds the values comma-separated.
        """
        listed = ",".join(choices) if choices is not None and "metavar" not in kw else None
        suffix = [f"env {env}"] if env else []
        if default is not None and default not in ([], ()):
            suffix.append(f"default {shown(default)}")
        text = f"{help} ({'; '.join(suffix)})" if suffix else help
        value = self.environ.get(env, "") if env else ""
        if env:
            self.env_vars.append(EnvVar(env, help, flags[0]))
        if append:
            if value:
                default = [v.strip() for v in value.split(",") if v.strip()]
            return self.add_argument(
                *flags, action=_ReplaceAppend, default=default, help=text, **kw
            )
        if value:
            default = FromEnv(value)
            default.env = env or ""
        convert = _converter(type, WHAT.get(type, type.__name__), choices)
        if listed is not None:
            kw["metavar"] = "{" + listed + "}"
        return self.add_argument(*flags, default=default, type=convert, help=text, **kw)

    def env_only(self, name: str, dest: str, help: str) -> None:
        """A setting read only from the environment (into ``dest``; None when unset or empty)."""
        self.env_vars.append(EnvVar(name, help))
        self.set_defaults(**{dest: self.environ.get(name) or None})

    def format_help(self) -> str:
        text = super().format_help()
        if not self.env_vars:
            return text
        width = max(len(v.name) for v in self.env_vars) + 2
        lines = [f"  {v.name:<{width}}{v.flag if v.flag else v.help}" for v in self.env_vars]
        return f"{text}\nenvironment variables:\n" + "\n".join(lines) + "\n"

    def error(self, message: str) -> NoReturn:
        """One line on standard error and :data:`EXIT_USAGE`, not the whole usage text."""
        self.exit(EXIT_USAGE, f"{self.prog}: {message} (see {self.prog} --help)\n")


def usage_error(program: str, message: str) -> int:
    """Say a usage problem found after parsing; the status to exit with."""
    print(f"{program}: {message}", file=sys.stderr)
    return EXIT_USAGE
