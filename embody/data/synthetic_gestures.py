"""Procedural co-speech gestures timed to words and prosody, on the TWH-layout skeleton.

This is the motion half of the synthetic corpus that trains the demo model: it is there to show the
machinery (features -> CSMP -> diffusion -> robot) with motion that is *measurably tied to the speech*,
not to look human. Four families, chosen by the words and their loudness:

- beats: a quick downward flick of the forearm and wrist (and a small nod) whose stroke lands on the
  onset of each stressed word, scaled by the word's loudness;
- deictics: an arm extended towards a side or the listener for words such as "there", "this", "you";
- iconics: both arms spread for "big"/"huge", hands close together for "small", an arm raised for
  "up"/"high", a circling hand for "round"/"around";
- metaphorics: a hand brought to the chest for self-reference ("I", "me", "my").

Each gesture has a preparation, a stroke aligned to its word, a hold over the word and a retraction, and
gestures blend additively in a pose-parameter space (shoulder elevation/azimuth/twist, elbow, wrist,
finger curl) with minimum-jerk weights, on top of low-frequency idle motion and breathing. Rotations
are built with ``scipy.spatial.transform.Rotation``. Axes are TWH's: Y up, facing +Z, left along +X.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np
from scipy.ndimage import gaussian_filter1d
from scipy.spatial.transform import Rotation

# Pose parameters of one arm, degrees (curl and point are 0..1).
PARAMS = ("elevation", "azimuth", "twist", "elbow", "wrist", "curl", "point")
NEUTRAL = np.array([14.0, 55.0, 0.0, 70.0, 0.0, 0.35, 0.0])

DEICTIC = {"there", "that", "those", "this", "these", "here", "look", "over", "you", "your", "yours"}
LISTENER = {"you", "your", "yours"}
SELF = {"i", "me", "my", "myself", "mine", "we", "our", "us"}
ICONIC = {
    "big": "big",
    "huge": "big",
    "large": "big",
    "wide": "big",
    "everything": "big",
    "all": "big",
    "world": "big",
    "everyone": "big",
    "enormous": "big",
    "small": "small",
    "little": "small",
    "tiny": "small",
    "bit": "small",
    "few": "small",
    "up": "up",
    "high": "up",
    "above": "up",
    "top": "up",
    "rise": "up",
    "sky": "up",
    "round": "round",
    "around": "round",
    "circle": "round",
    "turn": "round",
    "again": "round",
}
STOPWORDS = {
    "a",
    "an",
    "the",
    "and",
    "or",
    "but",
    "of",
    "to",
    "in",
    "on",
    "at",
    "is",
    "it",
    "its",
    "be",
    "am",
    "are",
    "was",
    "were",
    "with",
    "for",
    "as",
    "so",
    "if",
    "do",
    "does",
    "did",
    "not",
    "no",
    "can",
    "will",
    "just",
    "then",
    "than",
    "too",
    "very",
    "from",
    "by",
    "has",
    "have",
    "had",
    "they",
    "them",
    "he",
    "she",
}

# Targets (same order as PARAMS); `None` = keep the neutral value.
_TARGETS: dict[str, tuple[float | None, ...]] = {
    "deictic_side": (78.0, 60.0, 0.0, 12.0, -5.0, 0.8, 1.0),
    "deictic_front": (72.0, 88.0, 0.0, 15.0, -5.0, 0.8, 1.0),
    "big": (68.0, 32.0, -10.0, 22.0, -10.0, 0.05, 0.0),
    "small": (32.0, 88.0, 28.0, 100.0, 5.0, 0.55, 0.0),
    "up": (150.0, 72.0, 0.0, 18.0, -10.0, 0.15, 0.0),
    "round": (55.0, 72.0, 10.0, 55.0, 0.0, 0.25, 0.0),
    "self": (22.0, 90.0, 38.0, 118.0, 10.0, 0.3, 0.0),
}


@dataclass(frozen=True)
class Word:
    start: float
    end: float
    text: str


@dataclass
class GestureEvent:
    """One gesture: ``kind`` on ``sides`` with its stroke at ``stroke`` (s), held until ``hold_end``."""

    kind: str
    sides: tuple[str, ...]
    stroke: float
    hold_end: float
    amplitude: float = 1.0
    prep_s: float = 0.35
    retract_s: float = 0.45
    word: str = ""
    extra: dict = field(default_factory=dict)

    @property
    def start(self) -> float:
        return self.stroke - self.prep_s

    @property
    def end(self) -> float:
        return self.hold_end + self.retract_s


def word_loudness(words: Sequence[Word], audio: np.ndarray, sr: int) -> np.ndarray:
    """RMS of each word's audio, normalised by the utterance's median word RMS (1 = typical)."""
    rms = []
    for w in words:
        seg = audio[int(w.start * sr) : max(int(w.end * sr), int(w.start * sr) + 1)]
        rms.append(float(np.sqrt(np.mean(np.square(seg, dtype=np.float64)))) if seg.size else 0.0)
    rms_arr = np.asarray(rms)
    ref = np.median(rms_arr[rms_arr > 0]) if np.any(rms_arr > 0) else 1.0
    return rms_arr / max(ref, 1e-9)


def plan_gestures(
    words: Sequence[Word], loudness: np.ndarray, rng: np.random.Generator
) -> list[GestureEvent]:
    """Choose gestures from the words: representational ones where the word calls for one, beats on
    the other stressed words, never two representational gestures overlapping on one arm."""
    events: list[GestureEvent] = []
    busy_until = {"left": -1.0, "right": -1.0}
    dominant = "right"
    for i, w in enumerate(words):
        token = w.text.lower().strip("'")
        amp = float(np.clip(loudness[i], 0.4, 1.8))
        kind, sides = None, ()
        if token in ICONIC:
            kind = ICONIC[token]
            sides = ("left", "right") if kind in ("big", "small") else (dominant,)
        elif token in DEICTIC:
            kind = "deictic_front" if token in LISTENER else "deictic_side"
            sides = (dominant if rng.random() < 0.7 else ("left" if dominant == "right" else "right"),)
        elif token in SELF:
            kind, sides = "self", (dominant,)
        stroke = w.start + 0.02
        if kind and all(busy_until[s] < stroke - 0.3 for s in sides):
            ev = GestureEvent(kind, sides, stroke, max(w.end + 0.1, stroke + 0.25), amp, word=w.text)
            if kind == "round":
                ev.extra["period"] = max(w.end - w.start, 0.4)
            events.append(ev)
            for s in sides:
                busy_until[s] = ev.end
            dominant = "left" if dominant == "right" else "right"
            continue
        stressed = token not in STOPWORDS and (len(token) > 3 or loudness[i] > 1.15)
        if stressed:
            side = dominant if rng.random() < 0.75 else ("left" if dominant == "right" else "right")
            sides = ("left", "right") if amp > 1.3 and rng.random() < 0.5 else (side,)
            events.append(
                GestureEvent("beat", sides, w.start + 0.03, w.start + 0.03, amp, 0.12, 0.18, w.text)
            )
    return events


def _min_jerk(x: np.ndarray) -> np.ndarray:
    x = np.clip(x, 0.0, 1.0)
    return x**3 * (10 - 15 * x + 6 * x**2)


def _weight(ev: GestureEvent, t: np.ndarray) -> np.ndarray:
    up = _min_jerk((t - ev.start) / ev.prep_s)
    down = 1.0 - _min_jerk((t - ev.hold_end) / ev.retract_s)
    return np.minimum(up, down)


def arm_tracks(
    events: Sequence[GestureEvent], t: np.ndarray, rng: np.random.Generator
) -> dict[str, np.ndarray]:
    """Pose parameters (T, 7) per arm: neutral + blended representational targets + beats + idle."""
    tracks = {}
    for side in ("left", "right"):
        base = np.tile(NEUTRAL, (t.size, 1))
        delta = np.zeros_like(base)
        wsum = np.zeros(t.size)
        for ev in events:
            if side not in ev.sides or ev.kind in ("beat", "nod"):
                continue
            w = _weight(ev, t)
            target = np.array([NEUTRAL[k] if v is None else v for k, v in enumerate(_TARGETS[ev.kind])])
            scale = np.array([min(ev.amplitude, 1.2)] * 4 + [1.0, 1.0, 1.0])
            d = np.tile((target - NEUTRAL) * scale, (t.size, 1))
            if ev.kind == "round":
                phase = 2 * np.pi * (t - ev.stroke) / ev.extra["period"]
                d[:, 0] += 14.0 * np.sin(phase)
                d[:, 1] += 14.0 * np.cos(phase)
            delta += w[:, None] * d
            wsum += w
        pose = base + delta / np.maximum(1.0, wsum)[:, None]
        for ev in events:  # beats ride on whatever the arm is doing
            if side in ev.sides and ev.kind == "beat":
                bump = np.exp(-0.5 * ((t - ev.stroke) / 0.07) ** 2) - 0.35 * np.exp(
                    -0.5 * ((t - ev.stroke - 0.16) / 0.08) ** 2
                )
                pose[:, 3] -= 16.0 * ev.amplitude * bump
                pose[:, 4] += 18.0 * ev.amplitude * bump
                pose[:, 0] += 4.0 * ev.amplitude * bump
        idle = gaussian_filter1d(rng.standard_normal((t.size, 4)), sigma=25, axis=0) * np.array([4, 6, 4, 6])
        pose[:, :4] += idle * 5.0
        tracks[side] = pose
    return tracks


def _arm_rotations(pose: np.ndarray, side: str) -> dict[str, Rotation]:
    """Local rotations of the arm joints (upper arm, forearm, wrist, fingers) from pose parameters."""
    sign = 1.0 if side == "left" else -1.0
    el, az, tw, elbow, wrist, curl, point = (
        np.radians(pose[:, k]) if k < 5 else pose[:, k] for k in range(7)
    )
    # upper-arm direction in the chest frame: hanging down at elevation 0, sideways at azimuth 0
    d = np.stack([sign * np.sin(el) * np.cos(az), -np.cos(el), np.sin(el) * np.sin(az)], axis=1)
    rest_dir = np.array([sign, 0.0, 0.0])
    axis = np.cross(rest_dir, d)
    s = np.linalg.norm(axis, axis=1, keepdims=True)
    c = d @ rest_dir
    align = Rotation.from_rotvec(axis / np.maximum(s, 1e-12) * np.arctan2(s[:, 0], c)[:, None])
    twist = Rotation.from_rotvec(d * (sign * tw)[:, None])
    j = f"b_{side[0]}_"
    rots = {
        j + "arm": twist * align,
        j + "forearm": Rotation.from_rotvec(np.outer(-sign * elbow, [0, 1, 0])),
        j + "wrist": Rotation.from_rotvec(np.outer(-sign * wrist, [0, 0, 1])),
    }
    for finger in ("index", "middle", "ring", "pinky"):
        amount = curl * (1.0 - point) if finger == "index" else curl
        for k, gain in zip((1, 2, 3), (0.9, 1.2, 0.8), strict=True):
            rots[f"{j}{finger}{k}"] = Rotation.from_rotvec(np.outer(-sign * amount * gain * 1.2, [0, 0, 1]))
    rots[j + "thumb1"] = Rotation.from_rotvec(np.outer(-sign * curl * 0.5, [0, 1, 0]))
    return rots


def body_rotations(
    events: Sequence[GestureEvent], t: np.ndarray, rng: np.random.Generator
) -> tuple[dict[str, Rotation], np.ndarray]:
    """Local rotations for every driven joint and the root translation (T, 3) in metres."""
    tracks = arm_tracks(events, t, rng)
    rots: dict[str, Rotation] = {}
    for side in ("left", "right"):
        rots.update(_arm_rotations(tracks[side], side))
    nod = np.zeros(t.size)
    turn = gaussian_filter1d(rng.standard_normal(t.size), 30) * 30.0
    lean = np.zeros(t.size)
    for ev in events:
        if ev.kind == "nod":
            nod += 7.0 * ev.amplitude * np.exp(-0.5 * ((t - ev.stroke) / 0.12) ** 2)
        elif ev.kind == "beat":
            nod += 6.0 * ev.amplitude * np.exp(-0.5 * ((t - ev.stroke - 0.02) / 0.09) ** 2)
            lean += 1.5 * ev.amplitude * np.exp(-0.5 * ((t - ev.stroke) / 0.25) ** 2)
        elif ev.kind.startswith("deictic"):
            toward = 18.0 if ev.sides == ("left",) else -18.0
            turn += (0.0 if ev.kind == "deictic_front" else toward) * _weight(ev, t)
    breathing = 1.2 * np.sin(2 * np.pi * t / 4.2)
    head = Rotation.from_euler("YX", np.radians(np.stack([turn, nod + 4.0], axis=1)))
    rots["b_head"] = head
    rots["b_neck0"] = Rotation.from_euler("Y", np.radians(0.3 * turn)[:, None])
    for name, share in (("b_spine1", 0.3), ("b_spine2", 0.35), ("b_spine3", 0.35)):
        rots[name] = Rotation.from_euler("X", np.radians(share * (lean + breathing))[:, None])
    sway = gaussian_filter1d(rng.standard_normal((t.size, 2)), 40, axis=0) * 0.08
    root = np.zeros((t.size, 3))
    root[:, 0] = sway[:, 0] * 0.3
    root[:, 2] = sway[:, 1] * 0.3
    return rots, root
