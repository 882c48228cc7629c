"""File formats at the edge: BVH and glTF in and out, dispatched on the file suffix.

Readers never modify their input; writers go through :func:`atomic_write`, so a failed or
interrupted write never leaves a partial file behind.
"""

from __future__ import annotations

import contextlib
import hashlib
import os
import tempfile
from collections.abc import Iterator
from pathlib import Path
from typing import IO

from ..errors import FormatError
from ..motion import Motion

MOTION_SUFFIXES = (".bvh", ".gltf", ".glb")


def file_sha256(path: str | os.PathLike) -> str:
    """SHA-256 of a file's bytes, read in 1 MiB blocks (provenance in style files, batch manifests)."""
    h = hashlib.sha256()
    with open(path, "rb") as fh:
        for block in iter(lambda: fh.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


@contextlib.contextmanager
def atomic_write(path: str | os.PathLike, mode: str = "w", **kwargs) -> Iterator[IO]:
    """Open a temporary file beside ``path``; rename it over ``path`` only if the block succeeds."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".part", dir=path.parent)
    try:
        os.chmod(tmp, _new_file_mode())  # mkstemp makes 0o600; give what open() would
        with os.fdopen(fd, mode, **kwargs) as fh:
            yield fh
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    except BaseException:
        with contextlib.suppress(FileNotFoundError):
            os.unlink(tmp)
        raise


def _new_file_mode() -> int:
    """0o666 less the process umask: the permissions a plain ``open(path, "w")`` gives a new file."""
    mask = os.umask(0)
    os.umask(mask)
    return 0o666 & ~mask


def load_motion(path: str | os.PathLike, animation: str | int | None = None) -> Motion:
    """Read a BVH, .gltf or .glb file as a :class:`Motion` (``animation`` picks a glTF clip)."""
    path = Path(path)
    suffix = path.suffix.lower()
    if not path.is_file():
        raise FormatError(path, "no such file")
    if suffix == ".bvh":
        from .bvh import read_bvh

        return read_bvh(path)
    if suffix in (".gltf", ".glb"):
        from .gltf import read_gltf

        return read_gltf(path, animation=animation)
    raise FormatError(path, f"unknown motion format {suffix!r}; use one of {', '.join(MOTION_SUFFIXES)}")


def save_motion(motion: Motion, path: str | os.PathLike, template: str | os.PathLike | None = None) -> None:
    """Write a motion as BVH or glTF (``template``: the asset whose meshes and skins to keep)."""
    path = Path(path)
    suffix = path.suffix.lower()
    if suffix == ".bvh":
        from .bvh import write_bvh

        write_bvh(motion, path)
    elif suffix in (".gltf", ".glb"):
        from .gltf import write_gltf

        write_gltf(motion, path, template=template)
    else:
        raise FormatError(path, f"unknown motion format {suffix!r}; use one of {', '.join(MOTION_SUFFIXES)}")
