"""BVH reader and writer.

Reads any rotation order per joint, 3 or 6 channels, End Sites, tabs and CRLF line ends. Position
channels **replace** the joint's OFFSET (the GENEA 2023 / Talking With Hands files put position
channels equal to the offsets on every joint; adding them would double every bone). Lengths are
converted to metres on read (unit detected from the skeleton's height unless given) and back to the
file's unit on write. Frame data is parsed by numpy in one pass; only a file that fails that fast path
is re-read line by line to name the offending line.
"""

from __future__ import annotations

import io
from pathlib import Path

import numpy as np

from embody.motion.errors import MotionFormatError
from embody.motion.motion import Motion
from embody.motion.skeleton import (
    KNOWN_CHANNELS,
    POSITION_CHANNELS,
    UNIT_SCALES,
    Skeleton,
    detect_units,
)

_NOT_TEXT_MAGIC = {
    b"RIFF": "a WAV/RIFF audio file",
    b"PK\x03\x04": "a zip/npz archive",
    b"\x93NUMPY": "a .npy array",
    b"ID3": "an MP3 file",
    b"fLaC": "a FLAC file",
    b"OggS": "an Ogg file",
}


def _read_text(path: Path) -> str:
    raw = path.read_bytes()
    for magic, what in _NOT_TEXT_MAGIC.items():
        if raw.startswith(magic):
            raise MotionFormatError(
                f"{path}: line 1: this is {what}, not a BVH text file; expected 'HIERARCHY'"
            )
    if b"\x00" in raw[:65536]:
        raise MotionFormatError(f"{path}: line 1: binary data (NUL bytes), not a BVH text file")
    try:
        text = raw.decode("utf-8-sig")
    except UnicodeDecodeError as exc:
        line = raw[: exc.start].count(b"\n") + 1
        raise MotionFormatError(f"{path}: line {line}: not UTF-8/ASCII text, not a BVH file") from None
    return text


class _Tokens:
    """Hierarchy tokens with their 1-based line numbers."""

    def __init__(self, path: Path, lines: list[str]):
        self.path = path
        self.items: list[tuple[str, int]] = []
        self.end_line = 0
        for i, line in enumerate(lines):
            words = line.split()
            if words and words[0] == "MOTION":
                self.motion_line = i
                break
            self.items.extend((w, i + 1) for w in words)
        else:
            self.motion_line = -1
        self.end_line = len(lines)
        self.pos = 0

    def peek(self) -> str | None:
        return self.items[self.pos][0] if self.pos < len(self.items) else None

    @property
    def line(self) -> int:
        if self.pos < len(self.items):
            return self.items[self.pos][1]
        return self.items[-1][1] if self.items else 1

    def next(self, expected: str) -> str:
        if self.pos >= len(self.items):
            raise MotionFormatError(
                f"{self.path}: line {self.line}: file ends inside the HIERARCHY; expected {expected}"
            )
        tok = self.items[self.pos][0]
        self.pos += 1
        return tok

    def expect(self, word: str) -> None:
        line = self.line
        tok = self.next(f"'{word}'")
        if tok != word:
            raise MotionFormatError(f"{self.path}: line {line}: found {tok!r}; expected '{word}'")

    def number(self, what: str) -> float:
        line = self.line
        tok = self.next(what)
        try:
            value = float(tok)
        except ValueError:
            raise MotionFormatError(f"{self.path}: line {line}: found {tok!r}; expected {what}") from None
        if not np.isfinite(value):
            raise MotionFormatError(f"{self.path}: line {line}: {what} is {tok}; expected a finite number")
        return value


def _parse_hierarchy(tokens: _Tokens):
    path = tokens.path
    names: list[str] = []
    parents: list[int] = []
    offsets: list[list[float]] = []
    channels: list[tuple[str, ...]] = []
    end_sites: list[tuple[int, list[float]]] = []

    tokens.expect("HIERARCHY")
    line = tokens.line
    tok = tokens.next("'ROOT'")
    if tok != "ROOT":
        raise MotionFormatError(f"{path}: line {line}: found {tok!r}; expected 'ROOT'")

    def joint(parent: int) -> None:
        line = decl_line = tokens.line
        name = tokens.next("a joint name")
        if name in ("{", "}"):
            raise MotionFormatError(f"{path}: line {line}: found {name!r}; expected a joint name")
        if name in names:
            raise MotionFormatError(
                f"{path}: line {line}: joint name {name!r} repeated; expected unique names"
            )
        index = len(names)
        names.append(name)
        parents.append(parent)
        tokens.expect("{")
        offset: list[float] | None = None
        chans: tuple[str, ...] | None = None
        while True:
            line = tokens.line
            tok = tokens.next(f"OFFSET, CHANNELS, JOINT, End Site or '}}' in joint {name!r}")
            if tok == "OFFSET":
                offset = [tokens.number(f"an OFFSET number of joint {name!r}") for _ in range(3)]
            elif tok == "CHANNELS":
                cline = tokens.line
                n_tok = tokens.next("a channel count")
                if not n_tok.isdigit():
                    raise MotionFormatError(
                        f"{path}: line {cline}: channel count {n_tok!r} of joint {name!r}; expected an int"
                    )
                n = int(n_tok)
                got = []
                for _ in range(n):
                    ln = tokens.line
                    c = tokens.next(f"{n} channel names for joint {name!r}")
                    if c not in KNOWN_CHANNELS:
                        raise MotionFormatError(
                            f"{path}: line {ln}: unknown channel {c!r} in joint {name!r}; expected one of "
                            f"{', '.join(KNOWN_CHANNELS)}"
                        )
                    got.append(c)
                if len(set(got)) != len(got):
                    raise MotionFormatError(f"{path}: line {cline}: joint {name!r} repeats a channel: {got}")
                if n == 0:
                    raise MotionFormatError(
                        f"{path}: line {cline}: joint {name!r} has CHANNELS 0; expected 3 or 6 channels"
                    )
                chans = tuple(got)
            elif tok == "JOINT":
                if offset is None or chans is None:
                    _missing(path, decl_line, name, offset, chans)
                if index == len(channels):
                    offsets.append(offset)
                    channels.append(chans)
                joint(index)
            elif tok == "End":
                if (tokens.peek() or "").lower() == "site":
                    tokens.next("Site")
                tokens.expect("{")
                tokens.expect("OFFSET")
                end = [tokens.number("an End Site OFFSET number") for _ in range(3)]
                tokens.expect("}")
                end_sites.append((index, end))
            elif tok == "}":
                if offset is None or chans is None:
                    _missing(path, decl_line, name, offset, chans)
                if index == len(channels):
                    offsets.append(offset)
                    channels.append(chans)
                return
            else:
                raise MotionFormatError(
                    f"{path}: line {line}: found {tok!r} in joint {name!r}; expected OFFSET, CHANNELS, JOINT,"
                    f" End Site or '}}'"
                )

    joint(-1)
    if tokens.peek() is not None:
        raise MotionFormatError(
            f"{path}: line {tokens.line}: found {tokens.peek()!r} after the ROOT joint; expected MOTION"
        )
    # Children are appended in file order, so their offsets list is filled when first needed.
    return names, parents, offsets, channels, end_sites


def _missing(path, decl_line, name, offset, chans) -> None:
    what = "OFFSET" if offset is None else "CHANNELS"
    if chans is None and offset is not None:
        raise MotionFormatError(
            f"{path}: line {decl_line}: joint {name!r} has no channels; expected a CHANNELS line "
            f"with 3 or 6 channels before its children"
        )
    raise MotionFormatError(
        f"{path}: line {decl_line}: joint {name!r} has no {what}; expected it before its children"
    )


def _header_value(path: Path, lines: list[str], i: int, key: str) -> tuple[str, int]:
    """The value after ``key`` (e.g. 'Frames:') on the next non-empty line at or after ``i``."""
    while i < len(lines) and not lines[i].strip():
        i += 1
    if i >= len(lines):
        raise MotionFormatError(f"{path}: line {i}: file ends after MOTION; expected '{key} ...'")
    line = lines[i].strip()
    if not line.startswith(key):
        raise MotionFormatError(f"{path}: line {i + 1}: found {line[:40]!r}; expected '{key} ...'")
    return line[len(key) :].strip(), i + 1


def read_bvh(path: str | Path, units: str | None = None) -> Motion:
    """Read a BVH file into a ``Motion`` in metres.

    ``units`` ('m', 'cm', 'mm', 'in') overrides the guess from the skeleton's height (see
    ``skeleton.detect_units``). Every problem is a ``MotionFormatError`` naming the file and line.
    """
    path = Path(path)
    text = _read_text(path)
    lines = text.splitlines()
    if not lines or not text.strip():
        raise MotionFormatError(f"{path}: line 1: empty file; expected 'HIERARCHY'")
    first = next((ln.split()[0] for ln in lines if ln.strip()), "")
    if first != "HIERARCHY":
        raise MotionFormatError(
            f"{path}: line 1: found {first[:40]!r}; expected 'HIERARCHY' (not a BVH file)"
        )
    tokens = _Tokens(path, lines)
    names, parents, offsets, channels, end_sites = _parse_hierarchy(tokens)
    if tokens.motion_line < 0:
        raise MotionFormatError(
            f"{path}: line {len(lines)}: no MOTION section; expected 'MOTION' after the "
            f"HIERARCHY (truncated file?)"
        )
    value, i = _header_value(path, lines, tokens.motion_line + 1, "Frames:")
    if not value.isdigit():
        raise MotionFormatError(f"{path}: line {i}: Frames: {value!r}; expected a non-negative integer")
    n_frames = int(value)
    frames_line = i
    value, i = _header_value(path, lines, i, "Frame Time:")
    try:
        frame_time = float(value)
    except ValueError:
        raise MotionFormatError(
            f"{path}: line {i}: Frame Time: {value!r}; expected seconds per frame"
        ) from None
    if not np.isfinite(frame_time) or frame_time <= 0:
        raise MotionFormatError(
            f"{path}: line {i}: Frame Time: {value}; expected a positive number of seconds"
        )
    if n_frames == 0:
        raise MotionFormatError(f"{path}: line {frames_line}: Frames: 0; expected at least one frame")

    n_ch = sum(len(c) for c in channels)
    data = _parse_frames(path, lines, i, n_frames, n_ch)

    offsets_u = np.asarray(offsets, dtype=np.float64)
    root_pos = offsets_u[0].copy()
    for k, c in enumerate(channels[0]):
        if c in POSITION_CHANNELS:
            root_pos["XYZ".index(c[0])] = data[0, k]
    unit = units or detect_units(offsets_u, np.asarray(parents), end_sites, root_pos)
    if unit not in UNIT_SCALES:
        raise MotionFormatError(f"{path}: unknown units {unit!r}; expected one of {sorted(UNIT_SCALES)}")
    scale = UNIT_SCALES[unit]
    skeleton = Skeleton(
        names,
        np.asarray(parents),
        offsets_u * scale,
        channels,
        [(p, np.asarray(o) * scale) for p, o in end_sites],
        scale,
    )
    return motion_from_channels(skeleton, data, _fps_from_frame_time(frame_time))


def _fps_from_frame_time(frame_time: float) -> float:
    """Files round the frame time (0.03333, 0.008333); snap to the integer rate it was rounded from
    when that is within 0.1 % (30.003 -> 30), otherwise keep the exact rate (0.0123 s -> 81.3 fps)."""
    fps = 1.0 / frame_time
    nearest = round(fps)
    if nearest > 0 and abs(fps - nearest) <= 1e-3 * nearest:
        return float(nearest)
    return fps


def _parse_frames(path: Path, lines: list[str], start: int, n_frames: int, n_ch: int) -> np.ndarray:
    """(n_frames, n_ch) floats from ``lines[start:]``: numpy fast path, per-line diagnosis on failure."""
    body = "\n".join(lines[start:])
    try:
        # numpy's C text reader: faster than fromstring or float() per value; blank lines are skipped.
        data = np.loadtxt(io.StringIO(body), dtype=np.float64, ndmin=2, comments=None)
    except ValueError:
        data = None
    if data is not None and data.shape == (n_frames, n_ch):
        _check_finite(path, data, lines, start)
        return data
    _diagnose_frames(path, lines, start, n_frames, n_ch)
    raise MotionFormatError(
        f"{path}: line {start + 1}: frame data could not be read; expected {n_frames} lines of {n_ch} numbers"
    )


def _check_finite(path: Path, data: np.ndarray, lines: list[str], start: int) -> None:
    bad = ~np.isfinite(data)
    if bad.any():
        f, c = np.argwhere(bad)[0]
        row_lines = [i + 1 for i in range(start, len(lines)) if lines[i].strip()]
        raise MotionFormatError(
            f"{path}: line {row_lines[f]} (frame {f}), value {c + 1}: {data[f, c]}; expected finite numbers"
        )


def _diagnose_frames(path: Path, lines: list[str], start: int, n_frames: int, n_ch: int) -> None:
    frame = 0
    for i in range(start, len(lines)):
        words = lines[i].split()
        if not words:
            continue
        if frame >= n_frames:
            raise MotionFormatError(
                f"{path}: line {i + 1}: more frame lines than the {n_frames} declared by 'Frames:'"
            )
        if len(words) != n_ch:
            raise MotionFormatError(
                f"{path}: line {i + 1} (frame {frame}): {len(words)} values; expected {n_ch}, one per channel"
            )
        for k, w in enumerate(words):
            try:
                v = float(w)
            except ValueError:
                raise MotionFormatError(
                    f"{path}: line {i + 1} (frame {frame}), value {k + 1}: {w!r}; expected a number"
                ) from None
            if not np.isfinite(v):
                raise MotionFormatError(
                    f"{path}: line {i + 1} (frame {frame}), value {k + 1}: {w}; expected finite numbers"
                )
        frame += 1
    if frame < n_frames:
        raise MotionFormatError(
            f"{path}: line {len(lines)}: truncated: {frame} frame lines; expected {n_frames} (Frames:)"
        )


def motion_from_channels(skeleton: Skeleton, data: np.ndarray, fps: float) -> Motion:
    """Channel values (T, C) in file units and degrees, in skeleton channel order -> ``Motion``."""
    T, J = data.shape[0], skeleton.n_joints
    angles = np.zeros((T, J, 3))
    trans = np.broadcast_to(skeleton.offsets, (T, J, 3)).copy()
    axis = {"X": 0, "Y": 1, "Z": 2}
    col = 0
    for j, chans in enumerate(skeleton.channels):
        r = 0
        for c in chans:
            if c in POSITION_CHANNELS:
                trans[:, j, axis[c[0]]] = data[:, col] * skeleton.scale
            else:
                angles[:, j, r] = data[:, col]
                r += 1
            col += 1
    has_pos = skeleton.has_position
    extra = None
    if has_pos[1:].any():
        extra = trans
    return Motion.from_euler(skeleton, fps, trans[:, 0].copy(), angles, degrees=True, translations=extra)


def motion_to_channels(motion: Motion) -> np.ndarray:
    """``Motion`` -> channel values (T, C) in file units and degrees, in skeleton channel order."""
    sk = motion.skeleton
    angles = motion.euler(degrees=True)
    trans = motion.local_translations() / sk.scale
    axis = {"X": 0, "Y": 1, "Z": 2}
    out = np.empty((motion.n_frames, sk.n_channels))
    col = 0
    for j, chans in enumerate(sk.channels):
        r = 0
        for c in chans:
            if c in POSITION_CHANNELS:
                out[:, col] = trans[:, j, axis[c[0]]]
            else:
                out[:, col] = angles[:, j, r]
                r += 1
            col += 1
    return out


def write_bvh(motion: Motion, path: str | Path, precision: int = 6) -> None:
    """Write ``motion`` as BVH in the skeleton's file unit (``skeleton.scale``), angles in degrees.

    Angles get ``precision`` decimals (5e-7 degrees); lengths enough for 1e-8 m in the file's unit.
    """
    path = Path(path)
    sk = motion.skeleton
    if motion.n_frames == 0:
        raise MotionFormatError(f"{path}: motion has zero frames; expected at least one to write")
    _check_writable(motion, path)
    out: list[str] = ["HIERARCHY"]
    ends: dict[int, list[np.ndarray]] = {}
    for p, o in sk.end_sites:
        ends.setdefault(p, []).append(o)
    children = [[] for _ in range(sk.n_joints)]
    for j in range(1, sk.n_joints):
        children[sk.parents[j]].append(j)

    def fmt(v: np.ndarray) -> str:
        digits = max(precision, int(np.ceil(-np.log10(1e-8 / sk.scale) - 1e-9)))
        return " ".join(f"{x / sk.scale:.{digits}f}" for x in v)

    def emit(j: int, depth: int) -> None:
        ind = "\t" * depth
        out.append(f"{ind}{'ROOT' if j == 0 else 'JOINT'} {sk.names[j]}")
        out.append(f"{ind}{{")
        out.append(f"{ind}\tOFFSET {fmt(sk.offsets[j])}")
        out.append(f"{ind}\tCHANNELS {len(sk.channels[j])} {' '.join(sk.channels[j])}")
        for c in children[j]:
            emit(c, depth + 1)
        for o in ends.get(j, []):
            out.append(f"{ind}\tEnd Site")
            out.append(f"{ind}\t{{")
            out.append(f"{ind}\t\tOFFSET {fmt(o)}")
            out.append(f"{ind}\t}}")
        out.append(f"{ind}}}")

    emit(0, 0)
    out.append("MOTION")
    out.append(f"Frames: {motion.n_frames}")
    out.append(f"Frame Time: {1.0 / motion.fps:.8f}")
    data = motion_to_channels(motion)
    # Positions get enough decimals for 1e-8 m whatever the unit (8 in metres, 6 in centimetres).
    pos_digits = max(precision, int(np.ceil(-np.log10(1e-8 / sk.scale) - 1e-9)))
    fmts = [f"%.{pos_digits if c in POSITION_CHANNELS else precision}f" for ch in sk.channels for c in ch]
    with open(path, "w", newline="\n") as fh:
        fh.write("\n".join(out) + "\n")
        np.savetxt(fh, data, fmt=fmts, delimiter=" ")


def _check_writable(motion: Motion, path: Path) -> None:
    """Refuse to drop motion the channel layout cannot carry (a rotating joint without rotation
    channels, a moving root without position channels) instead of writing a silently different clip."""
    sk = motion.skeleton
    for j, chans in enumerate(sk.channels):
        n_rot = sum(c not in POSITION_CHANNELS for c in chans)
        if n_rot < 3:
            angle = np.linalg.norm(motion.rotations[:, j], axis=-1)
            if (angle > 1e-9).any():
                f = int(np.argmax(angle > 1e-9))
                raise MotionFormatError(
                    f"{path}: joint {sk.names[j]!r} rotates in frame {f} but has channels {list(chans)}; "
                    f"expected three rotation channels to write it"
                )
    if not sk.has_position[0]:
        moved = np.abs(motion.root_translation - sk.offsets[0]).max(axis=1) > 1e-9
        if moved.any():
            raise MotionFormatError(
                f"{path}: the root {sk.names[0]!r} moves in frame {int(np.argmax(moved))} but has no"
                f" position channels; expected Xposition Yposition Zposition on the root to write it"
            )
