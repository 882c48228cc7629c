"""The studio's one folder: every file it reads or writes lies inside it.

A path typed or picked in the page is taken relative to the folder. An absolute path, a ``..``
component, or a path that leaves the folder through a symlink is refused with
:class:`PathRefused`, so the page can never read or overwrite a file elsewhere on the machine.
"""

from __future__ import annotations

import os
from pathlib import Path

from ..errors import StylegraftError

MOTION_SUFFIXES = (".bvh", ".glb", ".gltf")
PROJECT_SUFFIXES = (".yaml", ".yml")


class PathRefused(StylegraftError):
    """A path outside the studio's folder (absolute, ``..`` or a symlink out of it)."""


class Folder:
    """The project folder the studio is confined to."""

    def __init__(self, root: str | os.PathLike) -> None:
        root = Path(root).expanduser()
        if not root.is_dir():
            raise StylegraftError(f"{root}: no such folder")
        self.root = root.resolve()

    def __repr__(self) -> str:
        return f"Folder({str(self.root)!r})"

    def resolve(self, rel: str | os.PathLike, *, must_exist: bool = False) -> Path:
        """The real path of ``rel`` inside the folder; anything leading out is refused."""
        text = os.fspath(rel).strip()
        if not text:
            raise PathRefused("no file name given; pick or type a file inside the project folder")
        if text.startswith("~") or Path(text).is_absolute() or Path(text).drive:
            raise PathRefused(
                f"{text!r} is an absolute path; give a path inside the project folder {self.root}"
            )
        parts = Path(text).parts
        if ".." in parts:
            raise PathRefused(f"{text!r} uses '..'; the studio only reads and writes inside {self.root}")
        real = (self.root / text).resolve()
        if not real.is_relative_to(self.root):
            raise PathRefused(
                f"{text!r} leads outside the project folder {self.root} (through a symlink); "
                "copy the file into the folder instead"
            )
        if must_exist and not real.is_file():
            raise PathRefused(f"{text!r}: no such file in {self.root}")
        return real

    def check(self, path: str | os.PathLike, what: str = "file") -> Path:
        """An absolute path (e.g. from a project file) that must lie inside the folder."""
        real = Path(path).expanduser().resolve()
        if not real.is_relative_to(self.root):
            raise PathRefused(
                f"{what} {str(path)!r} is outside the project folder {self.root}; the studio only "
                "reads and writes inside it (copy the file into the folder)"
            )
        return real

    def relative(self, path: str | os.PathLike) -> str:
        """``path`` (inside the folder) as a folder-relative POSIX string."""
        return self.check(path).relative_to(self.root).as_posix()

    def files(self, suffixes: tuple[str, ...]) -> list[str]:
        """Folder-relative names of the files with these suffixes, symlinks out of it left out."""
        out = []
        for dirpath, dirnames, filenames in os.walk(self.root):
            dirnames[:] = sorted(d for d in dirnames if not d.startswith("."))
            for name in sorted(filenames):
                if not name.lower().endswith(suffixes):
                    continue
                real = (Path(dirpath) / name).resolve()
                if real.is_relative_to(self.root) and real.is_file():
                    out.append((Path(dirpath) / name).relative_to(self.root).as_posix())
        return sorted(out)

    def motion_files(self) -> list[str]:
        return self.files(MOTION_SUFFIXES)

    def project_files(self) -> list[str]:
        return self.files(PROJECT_SUFFIXES)
