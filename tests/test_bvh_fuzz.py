"""Fuzzing the BVH reader: any damage to a real file gives FormatError or a valid Motion."""

from __future__ import annotations

import re
import warnings

import numpy as np
from conftest import SHARED_DATA
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from stylegraft.errors import FormatError
from stylegraft.io.bvh import parse_bvh

FRAMES_KEPT = 3

SYNTHETIC = """HIERARCHY
ROOT Hips
{
\tOFFSET 0 0 0
\tCHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation
\tJOINT Spine
\t{
\t\tOFFSET 0 10 0
\t\tCHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation
\t\tJOINT Head
\t\t{
\t\t\tOFFSET 0 8 1e-05
\t\t\tCHANNELS 3 Yrotation Xrotation Zrotation
\t\t\tEnd Site
\t\t\t{
\t\t\t\tOFFSET 0 4 0
\t\t\t}
\t\t}
\t}
}
MOTION
Frames: 3
Frame Time: 0.0333333
0 90 0 0 0 0 0 10 0 5 -3 2 1 2 3
1 91 0 1 0 0 0 10 0 5 -3 2 1 2 3
2 92 0 2 0 0 0 10 0 5 -3 2 1 2 3.5e-2
"""


def base_text() -> str:
    """A small real Bandai clip cut to a few frames (the synthetic file when data is missing)."""
    path = SHARED_DATA / "bandai" / "dataset-1_run_normal_001.bvh"
    if not path.exists():
        return SYNTHETIC
    header, rest = path.read_text().split("Frame Time:", 1)
    frame_time, frames = rest.split("\n", 1)
    header = re.sub(r"Frames:\s*\d+", f"Frames: {FRAMES_KEPT}", header)
    kept = "\n".join(frames.split("\n")[:FRAMES_KEPT])
    return f"{header}Frame Time:{frame_time}\n{kept}\n"


BASE = base_text()
PIECES = re.split(r"(\s+)", BASE)  # even indices: tokens, odd: the whitespace between them
TOKENS = list(range(0, len(PIECES), 2))

NASTY = [
    "nan", "-nan", "inf", "-inf", "1e400", "-1e400", "1e308", "1e12", "-1e11", "9" * 40, "0",
    "-0", "1e-320", "{", "}", "{}", "JOINT", "ROOT", "End", "Site", "OFFSET", "CHANNELS", "MOTION",
    "HIERARCHY", "Frames:", "Frame", "Time:", "6", "3", "-1", "7", "abc", "Xrotation",
    "Yposition", "\x00", "\x1a", "\xe9", "\ufeff", "0x10", "1,5", "", "\n", "\r", "\t",
]

edit = st.one_of(
    st.tuples(st.just("delete"), st.sampled_from(TOKENS)),
    st.tuples(st.just("duplicate"), st.sampled_from(TOKENS)),
    st.tuples(st.just("replace"), st.sampled_from(TOKENS), st.sampled_from(NASTY)),
    st.tuples(st.just("swap"), st.sampled_from(TOKENS), st.sampled_from(TOKENS)),
)


def apply(edits: list[tuple], cut: int | None) -> str:
    """The base text with token edits applied, then cut at character ``cut``."""
    pieces = list(PIECES)
    for op, i, *arg in edits:
        if op == "delete":
            pieces[i] = ""
        elif op == "duplicate":
            pieces[i] = f"{pieces[i]} {pieces[i]}"
        elif op == "replace":
            pieces[i] = arg[0]
        else:
            pieces[i], pieces[arg[0]] = pieces[arg[0]], pieces[i]
    text = "".join(pieces)
    return text if cut is None else text[:cut]


def check(data: bytes | str) -> None:
    """FormatError, or a Motion with finite arrays and unit quaternions: nothing else."""
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            m = parse_bvh(data, "fuzz.bvh")
    except FormatError as exc:
        assert exc.line is None or exc.line >= 1
        return
    sk = m.skeleton
    assert m.num_frames >= 1 and np.isfinite(m.fps) and m.fps > 0
    arrays = [m.root_pos, m.rot_local, sk.offsets, sk.end_site_offsets]
    arrays += [] if m.pos_local is None else [m.pos_local]
    assert all(np.all(np.isfinite(a)) for a in arrays)
    assert np.allclose(np.linalg.norm(m.rot_local, axis=-1), 1.0, atol=1e-9)


FUZZ = settings(max_examples=200, deadline=None, suppress_health_check=[HealthCheck.too_slow])


def test_base_text_is_valid():
    """The unmutated base text reads, so mutations start from a valid file."""
    m = parse_bvh(BASE)
    assert m.num_frames == FRAMES_KEPT


@FUZZ
@given(st.lists(edit, min_size=1, max_size=4), st.none() | st.integers(0, len(BASE)))
def test_mutated_text_reads_or_raises_format_error(edits, cut):
    """Deleted, duplicated, swapped and replaced tokens plus truncation never crash the reader."""
    check(apply(edits, cut))


@FUZZ
@given(st.integers(0, len(BASE)))
def test_truncated_text_reads_or_raises_format_error(cut):
    """A file cut at any character never crashes the reader."""
    check(BASE[:cut])


@settings(max_examples=100, deadline=None)
@given(st.binary(max_size=300), st.integers(0, len(BASE)))
def test_injected_bytes_read_or_raise_format_error(junk, at):
    """Random bytes spliced into the file never crash the reader."""
    raw = BASE.encode()
    check(raw[:at] + junk + raw[at:])
