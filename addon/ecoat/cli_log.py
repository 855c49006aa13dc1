"""What the ``ecoat`` command line reports, read from the structured lines it
writes for the add-on. No bpy here.

With ``ECOAT_LOG_FORMAT=json`` in its environment (``environment()``), ecoat
writes each log line to standard error as one JSON object: ``{"level":
"info", "message": "..."}``, and a progress line also ``"progress": {"what":
"packing", "done": 3, "total": 8}`` (``plugin/include/ecoat/log.h``). A line
that is not JSON (a crash of the dynamic loader, say) reads as an error.
"""

from __future__ import annotations

import json
import os
from dataclasses import dataclass


@dataclass(frozen=True)
class Progress:
    what: str
    done: int
    total: int

    @property
    def fraction(self) -> float:
        return min(1.0, max(0.0, self.done / self.total)) if self.total > 0 else 0.0


@dataclass(frozen=True)
class Record:
    level: str  # debug, info, warning, error
    message: str
    progress: Progress | None = None


def environment() -> dict[str, str]:
    """The environment to run ecoat in: this process's, with JSON log lines."""
    return {**os.environ, "ECOAT_LOG_FORMAT": "json"}


def parse(line: str) -> Record | None:
    """One line of ecoat's standard error; None for a blank one."""
    line = line.strip()
    if not line:
        return None
    try:
        data = json.loads(line)
        level, message = str(data["level"]), str(data["message"])
        progress = data.get("progress")
        if isinstance(progress, dict):
            return Record(
                level, message, Progress(str(progress["what"]), int(progress["done"]), int(progress["total"]))
            )
        return Record(level, message)
    except (ValueError, KeyError, TypeError, AttributeError):
        return Record("error", line)


def messages(text: str, level: str) -> list[str]:
    """The messages of LEVEL in a run's whole standard error."""
    return [r.message for r in map(parse, text.splitlines()) if r is not None and r.level == level]


def last_error(text: str, fallback: str) -> str:
    """The last error a run reported, or FALLBACK when it reported none."""
    errors = messages(text, "error")
    return errors[-1] if errors else fallback
