"""Logging of the three programs: stdlib :mod:`logging`, one line per event on standard error.

``--log-level`` (env ``EPHE_LOG_LEVEL``) and ``--log-format`` (env ``EPHE_LOG_FORMAT``):
``text`` for a person, ``json`` for a container's log collector (one JSON object per line with
``time``, ``level``, ``logger``, ``message`` and the event's own fields, those given as
``extra=``). A program's real output (an id, a table) stays on standard output.
"""

from __future__ import annotations

import json
import logging
import sys
from dataclasses import dataclass
from datetime import UTC, datetime
from typing import Any, Literal, TextIO

from ephe.cli.options import Parser

LEVELS = ("debug", "info", "warning", "error", "critical")
FORMATS = ("text", "json")
#: the attributes every LogRecord has; any other is a field the caller passed with ``extra=``
_STANDARD = frozenset(vars(logging.LogRecord("", 0, "", 0, "", None, None))) | {
    "message",
    "asctime",
    "taskName",
    "color_message",  # uvicorn's message again with terminal colours
}


@dataclass(frozen=True)
class LogSettings:
    level: str = "info"
    format: Literal["text", "json"] = "text"


def add_logging(parser: Parser, default: str = "info") -> None:
    parser.option(
        "--log-level",
        env="EPHE_LOG_LEVEL",
        default=default,
        type=str.lower,
        choices=LEVELS,
        help="the least severe log events shown",
    )
    parser.option(
        "--log-format",
        env="EPHE_LOG_FORMAT",
        default="text",
        choices=FORMATS,
        help="text for a person, json for a log collector (one object per line)",
    )


def fields(record: logging.LogRecord) -> dict[str, Any]:
    """The event's own fields (``extra=``)."""
    return {k: v for k, v in vars(record).items() if k not in _STANDARD and not k.startswith("_")}


class JsonLines(logging.Formatter):
    """One JSON object per event: time (UTC, ISO 8601), level, logger, message, fields."""

    def format(self, record: logging.LogRecord) -> str:
        event: dict[str, Any] = {
            "time": datetime.fromtimestamp(record.created, UTC).isoformat(timespec="milliseconds"),
            "level": record.levelname,
            "logger": record.name,
            "message": record.getMessage(),
            **fields(record),
        }
        if record.exc_info:
            event["exception"] = self.formatException(record.exc_info)
        return json.dumps(event, default=str, ensure_ascii=False)


class TextLine(logging.Formatter):
    """``TIME LEVEL logger: message`` (the message already says the fields in words); a
    traceback follows on its own lines."""

    def __init__(self) -> None:
        super().__init__("%(asctime)s %(levelname)s %(name)s: %(message)s")


def configure(settings: LogSettings, stream: TextIO | None = None) -> None:
    """Send every logger's events at ``settings.level`` and above to ``stream`` (stderr)."""
    handler = logging.StreamHandler(stream or sys.stderr)
    handler.setFormatter(JsonLines() if settings.format == "json" else TextLine())
    root = logging.getLogger()
    for old in list(root.handlers):
        root.removeHandler(old)
    root.addHandler(handler)
    root.setLevel(settings.level.upper())


def configure_from(args: Any, *, quiet: bool = False) -> LogSettings:
    """Logging as the parsed ``--log-level``/``--log-format`` say (``quiet``: warnings up)."""
    level = args.log_level
    if quiet and LEVELS.index(level) < LEVELS.index("warning"):
        level = "warning"
    settings = LogSettings(level=level, format=args.log_format)
    configure(settings)
    return settings
