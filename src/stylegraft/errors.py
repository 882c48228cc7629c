"""The one error family of stylegraft.

Every failure a user can cause (a broken file, an unknown joint, a bad project key) raises a
subclass of :class:`StylegraftError` whose message names the file, line or key and says what to
do. The CLI turns these into one line on stderr and a non-zero exit; anything else is a bug.
"""

from __future__ import annotations

import difflib
from collections.abc import Iterable


class StylegraftError(Exception):
    """Base class for every error a user can cause."""


class FormatError(StylegraftError):
    """A motion or asset file cannot be read: names the file, the line and what is wrong."""

    def __init__(self, path: object, message: str, line: int | None = None) -> None:
        where = f"{path}:{line}" if line is not None else f"{path}"
        super().__init__(f"{where}: {message}")
        self.path = path
        self.line = line
        self.detail = message


class SkeletonError(StylegraftError):
    """A skeleton is inconsistent (cycle, unsorted parents, unknown joint...)."""


class ProjectError(StylegraftError):
    """A project, style or manifest file is invalid: names the key path and the fix."""


class SolveError(StylegraftError):
    """The transfer cannot be set up or solved (degenerate group, zero neutral range...)."""


def unknown_name(kind: str, name: str, known: Iterable[str], where: str = "") -> str:
    """Message for an unknown name, with the closest known names as suggestions."""
    known = list(known)
    close = difflib.get_close_matches(name, known, n=3, cutoff=0.5)
    hint = f"; did you mean {', '.join(repr(c) for c in close)}?" if close else ""
    listing = ", ".join(known[:40]) + (" …" if len(known) > 40 else "")
    place = f" in {where}" if where else " known"
    return f"{kind} {name!r} is not{place}{hint} (known: {listing})"
