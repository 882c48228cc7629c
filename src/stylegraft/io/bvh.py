"""BVH (Biovision Hierarchy) in and out: a forgiving reader and a faithful writer.

Why our own parser: no PyPI BVH library reads files with position channels on every joint (the
Bandai dataset) correctly into numpy arrays. ``pybvh`` refuses them, ``bvhtoolbox`` and
``fairmotion`` place joints metres off, and ``bvhio`` is correct but slow and rewrites Euler
orders and End Site offsets on write. The format is small enough that ~300 lines of numpy do it.

Conventions
    * Rotation channels compose left to right as intrinsic Euler angles: "Zrotation Xrotation
      Yrotation" means R = Rz Rx Ry, converted with ``quat.from_euler(radians, "ZXY")``. Degrees
      never leave this module.
    * Position channels **replace** the matching component of the joint's OFFSET (what Blender
      does; Bandai files have six channels on every joint and only make sense that way). A joint
      with only some position channels keeps the other components of its OFFSET.
    * ``Motion.pos_local`` is set only when some non-root joint has position channels.
    * The translation is applied before the rotation whatever the order of the channels.

Reader choices (forgiving about layout, strict about data)
    * Any channel order and count per joint (0 to 6, each channel at most once), rotation
      before or after position channels, tabs or spaces, CRLF/CR/LF, blank lines, scientific
      notation, case-insensitive keywords, braces on the keyword's line, a UTF-8 BOM, a trailing
      DOS end-of-file byte, joint names with spaces (the rest of the line).
    * One non-blank line is one frame, and it must hold exactly one value per channel.
    * ``Frames: N`` with fewer frame lines is an error (expected vs found). With **more** frame
      lines, the declared N are read and the rest is ignored with a warning: several exporters
      write a trailing extra frame, and the header is the author's statement of intent. Without a
      ``Frames:`` line every frame line is read.
    * Every broken file raises :class:`~stylegraft.errors.FormatError` naming file and line:
      ``nan``/``inf``, values beyond ±1e12 (nothing real is that large, and they overflow
      forward kinematics), a missing or non-positive ``Frame Time``, no frames, unknown or
      repeated channels, unbalanced braces, duplicate joint names, empty or binary files.

Writer choices
    * Keeps joint names, hierarchy, channel layout (order and count per joint), Euler orders,
      End Site offsets and the frame time. Numbers are written with ``%.12g``: values that came
      from a file print as short as they were read (the Bandai clips rewrite to the same size),
      and unwrapped angles of several turns keep sub-micro-degree precision (``%.9g`` left
      1.5e-8 x height of error on walk_proud, ``%.12g`` leaves 2e-15).
    * A layout that cannot express the motion is widened, never silently lossy: a joint whose
      translation differs from its OFFSET in an unanimated component gains that position
      channel; a joint with fewer than three rotation channels that is rotated about another
      axis gains the missing rotation channels (appended at the end of its list).
    * Euler angles are kept continuous over time: per frame the equivalent triple
      (a + 180, 180 - b, c + 180) is used when it is nearer the previous frame, then multiples
      of 360 are removed (``np.unwrap``), so curves do not jump in Blender's graph editor.
    * Joints are written in depth-first order (the only order BVH can express); a skeleton whose
      indices are already depth-first (every skeleton read from BVH) keeps its order.
    * Files are written through :func:`~stylegraft.io.atomic_write`.
"""

from __future__ import annotations

import os
import re
import warnings
from dataclasses import dataclass, field
from pathlib import Path
from typing import NoReturn

import numpy as np

from .. import quat
from ..errors import FormatError, StylegraftError
from ..motion import Motion
from ..skeleton import POSITION_CHANNELS, ROTATION_CHANNELS, Skeleton

__all__ = ["format_bvh", "parse_bvh", "read_bvh", "write_bvh"]

_CHANNELS = {c.lower(): c for c in POSITION_CHANNELS + ROTATION_CHANNELS}
_AXIS = {"X": 0, "Y": 1, "Z": 2}
MAX_ABS_VALUE = 1e12
NUMBER_FORMAT = "%.12g"  # short for values read from a file, precise for unwrapped angles
_TOKEN = re.compile(r"[{}]|[^\s{}]+")
_MOTION_LINE = re.compile(rb"^[ \t]*MOTION[ \t]*$", re.MULTILINE | re.IGNORECASE)
_FRAMES = re.compile(rb"frames\s*:?\s*(\S+)", re.IGNORECASE)
_FRAME_TIME = re.compile(rb"frame\s*time\s*:?\s*(\S+)", re.IGNORECASE)
_SPACE = np.zeros(256, dtype=bool)
_SPACE[list(b" \t\n\r\x0b\x0c")] = True
_CONTROL = np.zeros(256, dtype=bool)
_CONTROL[[b for b in range(32) if b not in b"\t\n\r\x0b\x0c"] + [127]] = True


# ------------------------------------------------------------------------------------------------
# reading
# ------------------------------------------------------------------------------------------------
def read_bvh(path: str | os.PathLike) -> Motion:
    """Read a BVH file as a :class:`Motion` (named after the file's stem)."""
    path = Path(path)
    try:
        data = path.read_bytes()
    except FileNotFoundError:
        raise FormatError(path, "no such file") from None
    except IsADirectoryError:
        raise FormatError(path, "is a directory, not a BVH file") from None
    except OSError as exc:
        raise FormatError(path, f"cannot read the file: {exc.strerror or exc}") from None
    return parse_bvh(data, path)


def parse_bvh(data: bytes | str, source: str | os.PathLike = "<bvh>") -> Motion:
    """Parse BVH text (bytes or str); ``source`` names the file in error messages."""
    if isinstance(data, str):
        data = data.encode("utf-8")
    data = _normalize(data, source)
    match = _MOTION_LINE.search(data)
    header = data if match is None else data[: match.start()]
    hier = _parse_hierarchy(_decode(header), source)
    if match is None:
        raise FormatError(source, "no MOTION section after the hierarchy (file truncated?)",
                          line=data.count(b"\n") + 1)
    motion_line = header.count(b"\n") + 1
    frames, frame_time, start, first_line = _motion_header(data, match.end(), motion_line, source)
    values = _frame_values(data[start:], first_line, frames, hier.num_channels, source)
    return _to_motion(hier, values, frame_time, source)


def _normalize(data: bytes, source: object) -> bytes:
    """Unify line endings, drop a BOM and DOS EOF byte; reject empty and binary input."""
    if data.startswith(b"\xef\xbb\xbf"):
        data = data[3:]
    data = data.rstrip(b"\x1a").replace(b"\r\n", b"\n").replace(b"\r", b"\n")
    if not data.strip():
        raise FormatError(source, "the file is empty; expected a BVH file starting with HIERARCHY",
                          line=1)
    bad = np.flatnonzero(_CONTROL[np.frombuffer(data, dtype=np.uint8)])
    if len(bad):
        line = data.count(b"\n", 0, int(bad[0])) + 1
        raise FormatError(source, f"binary data (byte 0x{data[bad[0]]:02x}): this is not a BVH "
                          "text file", line=line)
    return data


def _decode(header: bytes) -> str:
    """Header text: UTF-8, or Latin-1 for old files with accented joint names."""
    try:
        return header.decode("utf-8")
    except UnicodeDecodeError:
        return header.decode("latin-1")


# -- hierarchy ----------------------------------------------------------------------------------
@dataclass
class _Hierarchy:
    """What the HIERARCHY block declares, in file order."""

    names: list[str] = field(default_factory=list)
    parents: list[int] = field(default_factory=list)
    offsets: list[list[float] | None] = field(default_factory=list)
    channels: list[tuple[str, ...] | None] = field(default_factory=list)
    lines: list[int] = field(default_factory=list)
    end_site_parents: list[int] = field(default_factory=list)
    end_site_offsets: list[list[float]] = field(default_factory=list)

    @property
    def num_channels(self) -> int:
        return sum(len(c or ()) for c in self.channels)


class _Cursor:
    """Header tokens with their line numbers, read one at a time."""

    def __init__(self, text: str, source: object) -> None:
        lines = text.split("\n")
        self.tokens = [(t, i + 1) for i, line in enumerate(lines) for t in _TOKEN.findall(line)]
        self.pos = 0
        self.source = source
        self.end_line = len(lines)

    def peek(self) -> tuple[str, int] | None:
        return self.tokens[self.pos] if self.pos < len(self.tokens) else None

    def take(self, expecting: str) -> tuple[str, int]:
        """Next token; at the end of the header, an error saying what was expected."""
        tok = self.peek()
        if tok is None:
            self.fail(f"the hierarchy ends while expecting {expecting}", self.end_line)
        self.pos += 1
        return tok

    def fail(self, message: str, line: int) -> NoReturn:
        raise FormatError(self.source, message, line=line)

    def rest_of_line(self, line: int) -> list[str]:
        """Tokens left on ``line`` up to (not including) a brace."""
        out = []
        while (tok := self.peek()) is not None and tok[1] == line and tok[0] not in "{}":
            out.append(self.take("")[0])
        return out

    def number(self, what: str) -> float:
        tok, line = self.take(what)
        return _header_float(tok, what, line, self.source)


def _header_float(tok: str, what: str, line: int, source: object) -> float:
    try:
        value = float(tok)
    except ValueError:
        raise FormatError(source, f"{what}: {tok!r} is not a number", line=line) from None
    if not np.isfinite(value) or abs(value) > MAX_ABS_VALUE:
        raise FormatError(source, f"{what}: {tok!r} is not a finite number below "
                          f"{MAX_ABS_VALUE:g}", line=line)
    return value


def _parse_hierarchy(text: str, source: object) -> _Hierarchy:
    """HIERARCHY and one ROOT block, read with an explicit stack (no recursion limit)."""
    cur = _Cursor(text, source)
    for keyword in ("HIERARCHY", "ROOT"):
        tok, line = cur.take(keyword)
        if tok.upper() != keyword:
            cur.fail(f"expected {keyword}, found {tok!r}: is this a BVH file?", line)
    hier = _Hierarchy()
    stack = [_open_joint(cur, hier, -1, line)]
    while stack:
        _joint_item(cur, hier, stack)
    extra = cur.peek()
    if extra is not None:
        hint = ("unbalanced braces: one '}' too many" if extra[0] == "}"
                else "expected MOTION after the ROOT block")
        cur.fail(f"unexpected {extra[0]!r} after the ROOT block closed ({hint})", extra[1])
    return hier


def _open_joint(cur: _Cursor, hier: _Hierarchy, parent: int, line: int) -> int:
    """Read a joint's name and '{'; register it and return its index."""
    name = " ".join(cur.rest_of_line(line))
    kind = "ROOT" if parent < 0 else "JOINT"
    if not name:
        cur.fail(f"{kind} without a name", line)
    if name in hier.names:
        first = hier.lines[hier.names.index(name)]
        cur.fail(f"duplicate joint name {name!r} (first defined on line {first}); joint names "
                 "must be unique", line)
    _expect_open(cur, f"{kind} {name}")
    hier.names.append(name)
    hier.parents.append(parent)
    hier.offsets.append(None)
    hier.channels.append(None)
    hier.lines.append(line)
    return len(hier.names) - 1


def _expect_open(cur: _Cursor, what: str) -> None:
    tok, line = cur.take(f"'{{' after {what}")
    if tok != "{":
        cur.fail(f"missing '{{' after {what}: found {tok!r}", line)


def _joint_item(cur: _Cursor, hier: _Hierarchy, stack: list[int]) -> None:
    """One item inside the innermost open joint block."""
    j = stack[-1]
    name = hier.names[j]
    opened = hier.lines[j]
    tok, line = cur.take(f"'}}' closing joint {name!r} (opened on line {opened}): missing '}}'")
    key = tok.upper()
    if key == "OFFSET":
        if hier.offsets[j] is not None:
            cur.fail(f"second OFFSET in joint {name!r}", line)
        hier.offsets[j] = [cur.number(f"OFFSET of joint {name!r}") for _ in range(3)]
    elif key == "CHANNELS":
        if hier.channels[j] is not None:
            cur.fail(f"second CHANNELS line in joint {name!r}", line)
        hier.channels[j] = _read_channels(cur, name, line)
    elif key == "JOINT":
        stack.append(_open_joint(cur, hier, j, line))
    elif key == "END":
        _read_end_site(cur, hier, j, line)
    elif tok == "}":
        _close_joint(cur, hier, stack.pop(), line)
    elif key == "ROOT":
        cur.fail("a second ROOT inside a joint block: missing '}' before it?", line)
    elif key == "MOTION":
        cur.fail(f"MOTION while joint {name!r} (line {opened}) is still open: missing '}}'", line)
    else:
        cur.fail(f"unexpected {tok!r} in joint {name!r}: expected OFFSET, CHANNELS, JOINT, "
                 "End Site or '}'", line)


def _close_joint(cur: _Cursor, hier: _Hierarchy, j: int, line: int) -> None:
    if hier.offsets[j] is None:
        cur.fail(f"joint {hier.names[j]!r} has no OFFSET", line)
    if hier.channels[j] is None:
        hier.channels[j] = ()


def _read_channels(cur: _Cursor, name: str, line: int) -> tuple[str, ...]:
    """``CHANNELS n c1 .. cn``: canonical channel names, each at most once."""
    tok, _ = cur.take("the channel count")
    count = int(tok) if re.fullmatch(r"[+-]?\d+", tok) else None
    if count is None:
        cur.fail(f"CHANNELS of joint {name!r}: the count {tok!r} is not a whole number", line)
    if not 0 <= count <= 6:
        cur.fail(f"CHANNELS of joint {name!r}: {count} channels; a joint has 0 to 6", line)
    listed = sum(1 for t in cur.tokens[cur.pos:cur.pos + count] if t[1] == line)
    out: list[str] = []
    for _ in range(count):
        tok, tline = cur.take(f"{count} channel names")
        canon = _CHANNELS.get(tok.lower())
        if canon is None:
            short = f"CHANNELS {count} but only {listed} names on its line; " if listed < count else ""
            cur.fail(f"{short}unknown channel name {tok!r} in joint {name!r}; valid names: "
                     f"{', '.join(_CHANNELS.values())}", tline)
        if canon in out:
            cur.fail(f"channel {canon} listed twice in joint {name!r}", tline)
        out.append(canon)
    return tuple(out)


def _read_end_site(cur: _Cursor, hier: _Hierarchy, parent: int, line: int) -> None:
    """``End Site { OFFSET x y z }`` (the word Site is optional, any case)."""
    nxt = cur.peek()
    if nxt is not None and nxt[1] == line and nxt[0].lower() == "site":
        cur.take("Site")
    where = f"End Site of joint {hier.names[parent]!r} (line {line})"
    _expect_open(cur, where)
    tok, tline = cur.take(f"OFFSET in the {where}")
    if tok.upper() != "OFFSET":
        cur.fail(f"expected OFFSET in the {where}, found {tok!r}", tline)
    offset = [cur.number(f"OFFSET of the {where}") for _ in range(3)]
    tok, tline = cur.take(f"'}}' closing the {where}")
    if tok != "}":
        cur.fail(f"missing '}}' closing the {where}: found {tok!r}", tline)
    hier.end_site_parents.append(parent)
    hier.end_site_offsets.append(offset)


# -- motion section -----------------------------------------------------------------------------
def _motion_header(
    data: bytes, pos: int, line: int, source: object
) -> tuple[int | None, float, int, int]:
    """``Frames:`` and ``Frame Time:`` after MOTION.

    Returns (declared frames or None, frame time, byte offset of the first frame line, its line).
    """
    frames: int | None = None
    frame_time: float | None = None
    pos += 1  # past the newline that ends the MOTION line
    line += 1
    while pos < len(data):
        end = data.find(b"\n", pos)
        end = len(data) if end < 0 else end
        text = data[pos:end].strip()
        if text.lower().startswith(b"frame"):
            if text.lower().startswith(b"frames"):
                frames = _declared_frames(text, line, source)
            else:
                frame_time = _declared_frame_time(text, line, source)
        elif text:
            break
        pos, line = end + 1, line + 1
    if frame_time is None:
        raise FormatError(source, "missing 'Frame Time:' line after MOTION (file truncated?); "
                          "add e.g. 'Frame Time: 0.0333333' for 30 fps", line=line - 1)
    return frames, frame_time, min(pos, len(data)), line


def _declared_frames(text: bytes, line: int, source: object) -> int:
    m = _FRAMES.fullmatch(text)
    value = _meta_float(m, text, line, source)
    if value != int(value) or value < 0:
        raise FormatError(source, f"Frames: {value:g} must be a whole number of frames (1 or more)",
                          line=line)
    if value == 0:
        raise FormatError(source, "Frames: 0 — the file has no frames; a BVH needs at least one",
                          line=line)
    return int(value)


def _declared_frame_time(text: bytes, line: int, source: object) -> float:
    m = _FRAME_TIME.fullmatch(text)
    value = _meta_float(m, text, line, source)
    if value <= 0 or not np.isfinite(1.0 / value):
        raise FormatError(source, f"Frame Time must be a positive number of seconds, got "
                          f"{value:g} (e.g. 0.0333333 for 30 fps)", line=line)
    return value


def _meta_float(m: re.Match | None, text: bytes, line: int, source: object) -> float:
    word = text.decode("latin-1")
    if m is None:
        raise FormatError(source, f"cannot read {word!r}: expected 'Frames: N' or "
                          "'Frame Time: seconds'", line=line)
    try:
        value = float(m.group(1))
    except ValueError:
        value = float("nan")
    if not np.isfinite(value):
        raise FormatError(source, f"cannot read {word!r}: {m.group(1).decode('latin-1')!r} is "
                          "not a finite number", line=line)
    return value


def _token_lines(data: bytes) -> np.ndarray:
    """0-based line of every whitespace-separated token of ``data``, without a Python loop."""
    buf = np.frombuffer(data, dtype=np.uint8)
    space = _SPACE[buf]
    starts = np.flatnonzero(~space & np.concatenate(([True], space[:-1])))
    return np.searchsorted(np.flatnonzero(buf == 10), starts)


def _frame_values(
    data: bytes, first_line: int, declared: int | None, num_channels: int, source: object
) -> np.ndarray:
    """The frame lines as one ``[F, C]`` array: one vectorized parse, errors name the line."""
    if num_channels == 0:
        raise FormatError(source, "the hierarchy declares no CHANNELS, so there is no motion to "
                          "read", line=first_line)
    tok_line = _token_lines(data)
    per_line = np.bincount(tok_line) if len(tok_line) else np.zeros(0, dtype=np.int64)
    frame_lines = np.flatnonzero(per_line)
    counts = per_line[frame_lines]
    found = len(frame_lines)
    if found == 0:
        raise FormatError(source, f"no frame lines after Frame Time (declared Frames: "
                          f"{declared}); the file has no frames", line=first_line)
    frames = found if declared is None else declared
    _check_line_counts(counts[:frames], frame_lines + first_line, num_channels, source)
    if found < frames:
        raise FormatError(source, f"Frames: {frames} declared but only {found} frame lines found "
                          "(file truncated?)", line=int(frame_lines[-1]) + first_line)
    if found > frames:
        warnings.warn(f"{source}: {found} frame lines but Frames: {frames} declared; reading the "
                      f"first {frames}", stacklevel=3)
    n = frames * num_channels
    values = _parse_floats(data.split()[:n], tok_line[:n] + first_line, source)
    return values.reshape(frames, num_channels)


def _check_line_counts(counts: np.ndarray, lines: np.ndarray, num_channels: int,
                       source: object) -> None:
    bad = np.flatnonzero(counts != num_channels)
    if len(bad):
        k = int(bad[0])
        what = "fewer" if counts[k] < num_channels else "more"
        raise FormatError(source, f"frame {k + 1} has {counts[k]} values, {what} than the "
                          f"{num_channels} channels the hierarchy declares (expected "
                          f"{num_channels})", line=int(lines[k]))


def _parse_floats(tokens: list[bytes], lines: np.ndarray, source: object) -> np.ndarray:
    """Tokens as floats; a non-number, nan, inf or absurd magnitude names its line."""
    try:
        values = np.array(tokens, dtype=np.float64)
    except ValueError:
        k = next((i for i, t in enumerate(tokens) if not _is_float(t)), 0)
        raise FormatError(source, f"{tokens[k].decode('latin-1')!r} is not a number",
                          line=int(lines[k])) from None
    bad = np.flatnonzero(~(np.abs(values) <= MAX_ABS_VALUE))
    if len(bad):
        k = int(bad[0])
        raise FormatError(source, f"value {tokens[k].decode('latin-1')!r} is not a finite number "
                          f"below {MAX_ABS_VALUE:g}", line=int(lines[k]))
    return values


def _is_float(token: bytes) -> bool:
    try:
        float(token)
    except ValueError:
        return False
    return True


# -- arrays -------------------------------------------------------------------------------------
def _to_motion(hier: _Hierarchy, values: np.ndarray, frame_time: float, source: object) -> Motion:
    """Channel values ``[F, C]`` in degrees and file units to a :class:`Motion`."""
    try:
        skeleton = Skeleton(
            names=tuple(hier.names),
            parents=np.array(hier.parents),
            offsets=np.array(hier.offsets, dtype=np.float64),
            channels=tuple(hier.channels),
            end_site_parents=np.array(hier.end_site_parents, dtype=np.int64),
            end_site_offsets=np.array(hier.end_site_offsets, dtype=np.float64).reshape(-1, 3),
        )
    except StylegraftError as exc:
        raise FormatError(source, f"invalid skeleton: {exc}", line=hier.lines[0]) from None
    trans = _translations(skeleton, values)
    pos_local = trans if skeleton.has_position_channels[1:].any() else None
    return Motion(skeleton=skeleton, fps=1.0 / frame_time, root_pos=trans[:, 0].copy(),
                  rot_local=_rotations(skeleton, values), pos_local=pos_local,
                  name=Path(str(source)).stem)


def _columns(skeleton: Skeleton) -> list[tuple[int, str, int]]:
    """(joint, channel, column) for every channel, in file order."""
    cols = []
    for j, chans in enumerate(skeleton.channels):
        cols += [(j, c, len(cols) + k) for k, c in enumerate(chans)]
    return cols


def _translations(skeleton: Skeleton, values: np.ndarray) -> np.ndarray:
    """[F, J, 3] offsets with the animated components replaced by their channels."""
    trans = np.repeat(skeleton.offsets[None], len(values), axis=0)
    pos = [(j, _AXIS[c[0]], col) for j, c, col in _columns(skeleton) if c in POSITION_CHANNELS]
    if pos:
        j, axis, col = (np.array(v) for v in zip(*pos))
        trans[:, j, axis] = values[:, col]
    return trans


def _rotations(skeleton: Skeleton, values: np.ndarray) -> np.ndarray:
    """[F, J, 4] local rotations: one ``from_euler`` per distinct channel order."""
    rot = quat.identity((len(values), skeleton.num_joints))
    by_order: dict[str, list[tuple[int, list[int]]]] = {}
    for j, c, col in _columns(skeleton):
        if c in ROTATION_CHANNELS:
            order = "".join(ch[0] for ch in skeleton.channels[j] if ch in ROTATION_CHANNELS)
            group = by_order.setdefault(order, [])
            if not group or group[-1][0] != j:
                group.append((j, []))
            group[-1][1].append(col)
    for order, items in by_order.items():
        joints = np.array([j for j, _ in items])
        cols = np.array([c for _, c in items])  # [Jg, k]
        rot[:, joints] = quat.from_euler(np.radians(values[:, cols]), order)
    return rot


# ------------------------------------------------------------------------------------------------
# writing
# ------------------------------------------------------------------------------------------------
def write_bvh(motion: Motion, path: str | os.PathLike) -> None:
    """Write ``motion`` as BVH; the file appears complete or not at all."""
    from . import atomic_write

    text = format_bvh(motion, target=path)
    with atomic_write(path, "w", encoding="utf-8", newline="\n") as fh:
        fh.write(text)


def format_bvh(motion: Motion, target: str | os.PathLike = "<bvh>") -> str:
    """The BVH text of ``motion`` (``target`` names the destination in error messages)."""
    skeleton = motion.skeleton
    _check_writable(motion, target)
    order = _dfs_order(skeleton)
    trans = motion.translations_local()
    layout = _write_layout(motion, trans, target)
    values = _channel_values(motion, trans, layout, order)
    lines = ["HIERARCHY", *_hierarchy_lines(skeleton, layout), "MOTION",
             f"Frames: {motion.num_frames}", "Frame Time: " + NUMBER_FORMAT % (1.0 / motion.fps)]
    header = "\n".join(lines) + "\n"
    row = " ".join([NUMBER_FORMAT] * values.shape[1]) + "\n"
    return header + (row * len(values)) % tuple((values + 0.0).ravel().tolist())


def _check_writable(motion: Motion, target: object) -> None:
    """Names BVH can hold and finite numbers (anything else would not read back)."""
    sk = motion.skeleton
    for name in sk.names:
        if not name or " ".join(name.split()) != name or "{" in name or "}" in name:
            raise FormatError(target, f"joint name {name!r} cannot be written to BVH: use a "
                              "non-empty name without braces, tabs, newlines or double spaces")
    for what, arr in (("rotations", motion.rot_local), ("translations", motion.translations_local())):
        if not np.all(np.isfinite(arr)):
            frame = int(np.nonzero(~np.isfinite(arr))[0][0])
            raise FormatError(target, f"motion {motion.name!r} has non-finite {what} at frame "
                              f"{frame}; cannot write it")


def _dfs_order(skeleton: Skeleton) -> list[int]:
    """Joints in depth-first pre-order (children in index order): the order of a BVH file."""
    out, stack = [], [0]
    while stack:
        j = stack.pop()
        out.append(j)
        stack.extend(reversed(skeleton.children[j]))
    return out


def _write_layout(motion: Motion, trans: np.ndarray, target: object) -> list[tuple[str, ...]]:
    """Each joint's channels, widened where the file's layout cannot express the motion."""
    sk = motion.skeleton
    tol_pos = 1e-7 * sk.height()
    layout = []
    for j, chans in enumerate(sk.channels):
        chans = tuple(_canonical_channel(c, sk.names[j], target) for c in chans)
        moved = np.abs(trans[:, j] - sk.offsets[j]).max(axis=0) > tol_pos
        missing_pos = [c for c, m in zip(POSITION_CHANNELS, moved) if m and c not in chans]
        layout.append(chans + tuple(missing_pos) + _missing_rotations(motion.rot_local[:, j], chans))
    if not any(layout):  # a file needs at least one channel per frame line to be readable
        layout[0] = ("Zrotation", "Xrotation", "Yrotation")
    return layout


def _canonical_channel(name: str, joint: str, target: object) -> str:
    canon = _CHANNELS.get(str(name).lower())
    if canon is None:
        raise FormatError(target, f"joint {joint!r} has unknown channel {name!r}; valid names: "
                          f"{', '.join(_CHANNELS.values())}")
    return canon


def _full_order(chans: tuple[str, ...]) -> str:
    """The joint's rotation letters completed to three axes (ZXY when it has none)."""
    letters = "".join(c[0] for c in chans if c in ROTATION_CHANNELS)
    if not letters:
        return "ZXY"
    return letters + "".join(a for a in "XYZ" if a not in letters)


def _missing_rotations(rot: np.ndarray, chans: tuple[str, ...]) -> tuple[str, ...]:
    """Rotation channels to add so that ``rot [F, 4]`` can be written exactly."""
    order = _full_order(chans)
    have = sum(c in ROTATION_CHANNELS for c in chans)
    if have == 3:
        return ()
    angles_deg = np.degrees(quat.to_euler(rot, order))
    if np.abs(angles_deg[:, have:]).max() <= 1e-6:
        return ()
    return tuple(f"{a}rotation" for a in order[have:])


def _channel_values(
    motion: Motion, trans: np.ndarray, layout: list[tuple[str, ...]], order: list[int]
) -> np.ndarray:
    """``[F, C]`` channel values (degrees, file units) in file column order."""
    angles_deg = _euler_degrees(motion.rot_local, layout)
    cols = [(j, c) for j in order for c in layout[j]]
    j = np.array([j for j, _ in cols], dtype=np.int64)
    axis = np.array([_full_order(layout[jj]).index(c[0]) if c in ROTATION_CHANNELS else _AXIS[c[0]]
                     for jj, c in cols], dtype=np.int64)
    is_rot = np.array([c in ROTATION_CHANNELS for _, c in cols], dtype=bool)
    values = np.where(is_rot, angles_deg[:, j, axis], trans[:, j, axis])
    return values.reshape(motion.num_frames, len(cols))


def _euler_degrees(rot_local: np.ndarray, layout: list[tuple[str, ...]]) -> np.ndarray:
    """[F, J, 3] continuous Euler angles in each joint's completed order: one call per order."""
    angles = np.zeros(rot_local.shape[:2] + (3,))
    groups: dict[tuple[str, bool], list[int]] = {}
    for j, chans in enumerate(layout):
        full = sum(c in ROTATION_CHANNELS for c in chans) == 3
        groups.setdefault((_full_order(chans), full), []).append(j)
    for (order, full), joints in groups.items():
        deg = np.degrees(quat.to_euler(rot_local[:, joints], order))
        angles[:, joints] = _continuous(deg, flip=full)
    return angles


def _wrap(deg: np.ndarray) -> np.ndarray:
    return (deg + 180.0) % 360.0 - 180.0


def _continuous(deg: np.ndarray, flip: bool) -> np.ndarray:
    """Euler angles ``[F, J, 3]`` with no jumps: nearest equivalent triple, then unwrap.

    Both triples (a, b, c) and (a+180, 180-b, c+180) give the same rotation, and the distance
    between the two branches is symmetric, so the greedy choice "switch when the other branch is
    nearer" is a cumulative parity over frames, computed without a loop.
    """
    if flip and len(deg) > 1:
        alt = np.stack([deg[..., 0] + 180.0, 180.0 - deg[..., 1], deg[..., 2] + 180.0], axis=-1)
        stay = np.abs(_wrap(deg[1:] - deg[:-1])).sum(axis=-1)
        switch = np.abs(_wrap(alt[1:] - deg[:-1])).sum(axis=-1)
        branch = np.cumsum(switch < stay - 1e-9, axis=0) % 2 == 1
        deg = deg.copy()
        deg[1:] = np.where(branch[..., None], alt[1:], deg[1:])
    deg = np.concatenate([_wrap(deg[:1]), deg[1:]], axis=0)
    return np.unwrap(deg, period=360.0, axis=0)


def _hierarchy_lines(skeleton: Skeleton, layout: list[tuple[str, ...]]) -> list[str]:
    """ROOT/JOINT/End Site blocks, indented with tabs, joints depth first."""
    sites: dict[int, list[np.ndarray]] = {}
    for p, off in zip(skeleton.end_site_parents, skeleton.end_site_offsets):
        sites.setdefault(int(p), []).append(off)
    lines: list[str] = []
    stack: list[tuple[str, int, int]] = [("open", 0, 0)]
    while stack:
        what, j, depth = stack.pop()
        ind = "\t" * depth
        if what == "close":
            lines += [s for off in sites.get(j, []) for s in _site_lines(off, ind)]
            lines.append(f"{ind}}}")
            continue
        kind = "ROOT" if j == 0 else "JOINT"
        chans = layout[j]
        lines += [f"{ind}{kind} {skeleton.names[j]}", f"{ind}{{",
                  f"{ind}\tOFFSET {_vec(skeleton.offsets[j])}",
                  f"{ind}\tCHANNELS {len(chans)}" + "".join(f" {c}" for c in chans)]
        stack.append(("close", j, depth))
        stack.extend(("open", k, depth + 1) for k in reversed(skeleton.children[j]))
    return lines


def _site_lines(offset: np.ndarray, ind: str) -> list[str]:
    return [f"{ind}\tEnd Site", f"{ind}\t{{", f"{ind}\t\tOFFSET {_vec(offset)}", f"{ind}\t}}"]


def _vec(v: np.ndarray) -> str:
    return " ".join(NUMBER_FORMAT % (x + 0.0) for x in v)
