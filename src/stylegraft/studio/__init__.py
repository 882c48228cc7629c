"""``stylegraft studio``: the paper's interactive setup (Section 6) in the browser.

:func:`serve` starts a :class:`Studio` on a project folder (or a project file in it) and returns
at once; the page is served on 127.0.0.1 unless another host is asked for. The studio holds no
math: it calls :mod:`stylegraft.pipeline`, :mod:`stylegraft.transfer` and :mod:`stylegraft.project`.
"""

from __future__ import annotations

from .app import Studio, serve
from .paths import Folder, PathRefused
from .state import Draft, GroupDraft

__all__ = ["Draft", "Folder", "GroupDraft", "PathRefused", "Studio", "serve"]
