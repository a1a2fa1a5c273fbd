"""The synthetic co-speech corpus: espeak-ng speech + procedural gestures, in the GENEA 2023 layout.

A take is a short dialogue of alternating turns between the main agent and an interlocutor (two
espeak-ng voices). Each speaker gestures while it speaks (see ``synthetic_gestures``) and only idles
and nods while it listens, so both conditioning streams (own speech and interlocutor speech) carry
information. Files are written exactly where the GENEA 2023 reader expects them
(``<split>/{main-agent,interloctr}/{bvh,wav,tsv}/<split>_2023_v0_<NNN>_<role>.*`` + ``metadata.csv``),
so ``embody prepare genea2023`` and ``embody train`` treat it like the real dataset. Everything is
seeded: the same seed gives the same corpus on any machine with the same espeak-ng.

The corpus is for showing the machinery (the demo model), never for claims about human-likeness.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import soundfile as sf

from embody.data import synthetic_gestures as sg
from embody.data.synthetic_skeleton import skeleton
from embody.data.synthetic_text import utterance
from embody.data.tts import ESPEAK_RATE, TimedWord, synthesize, write_word_timings
from embody.motion import Motion, write_bvh

FPS = 30.0
VOICES = {"main-agent": "en-us", "interloctr": "en-gb"}


@dataclass(frozen=True)
class Turn:
    role: str
    text: str


def motion_for_words(
    words: Sequence[TimedWord | sg.Word],
    audio: np.ndarray,
    sr: int,
    duration_s: float,
    seed: int,
    *,
    listening: Sequence[TimedWord | sg.Word] = (),
    fps: float = FPS,
) -> Motion:
    """Gestures for ``words`` (the agent's own speech), listener nods for ``listening`` words."""
    rng = np.random.default_rng(seed)
    own = [sg.Word(w.start, w.end, w.text) for w in words]
    loud = sg.word_loudness(own, audio, sr) if own else np.zeros(0)
    events = sg.plan_gestures(own, loud, rng)
    for w in listening:  # a listener nods now and then on the other's content words
        token = w.text.lower()
        if token not in sg.STOPWORDS and len(token) > 4 and rng.random() < 0.3:
            events.append(sg.GestureEvent("nod", (), w.start + 0.1, w.start + 0.1, 0.6, 0.1, 0.2, w.text))
    n = max(int(round(duration_s * fps)), 1)
    t = np.arange(n) / fps
    rots, root = sg.body_rotations(events, t, rng)
    sk = skeleton()
    rv = np.zeros((n, sk.n_joints, 3))
    for name, rot in rots.items():
        rv[:, sk.index(name)] = rot.as_rotvec()
    root_translation = root + sk.offsets[0]
    return Motion.from_rotations(sk, fps, root_translation, rv.reshape(-1, 3))


def synthesize_take(turns: Sequence[Turn], out: dict[str, Path], stem: str, seed: int) -> dict[str, list]:
    """Write one take: per role a wav (the role's own speech, silence otherwise), a tsv and a BVH
    (gesturing while speaking, nodding while listening). ``out[role]`` is that role's folder, holding
    bvh/, wav/ and tsv/."""
    tmp = out["main-agent"] / "_turns"
    tmp.mkdir(parents=True, exist_ok=True)
    pieces, words = {r: [] for r in VOICES}, {r: [] for r in VOICES}
    t = 0.0
    for k, turn in enumerate(turns):
        wav = tmp / f"{stem}_{k}.wav"
        spoken = synthesize(turn.text, wav, voice=VOICES[turn.role], lead_in_s=0.25, tail_s=0.35)
        audio, _ = sf.read(wav, dtype="float32")
        wav.unlink()
        for role in VOICES:
            pieces[role].append(audio if role == turn.role else np.zeros_like(audio))
        words[turn.role] += [TimedWord(w.start + t, w.end + t, w.text) for w in spoken]
        t += audio.size / ESPEAK_RATE
    tmp.rmdir()
    for role in VOICES:
        sf.write(
            out[role] / "wav" / f"{stem}_{role}.wav", np.concatenate(pieces[role]), ESPEAK_RATE, "PCM_16"
        )
        write_word_timings(words[role], out[role] / "tsv" / f"{stem}_{role}.tsv")
    for role, other in (("main-agent", "interloctr"), ("interloctr", "main-agent")):
        audio = np.concatenate(pieces[role])
        seed_role = seed if role == "main-agent" else seed + 1
        motion = motion_for_words(words[role], audio, ESPEAK_RATE, t, seed_role, listening=words[other])
        write_bvh(motion, out[role] / "bvh" / f"{stem}_{role}.bvh")
    return words


def make_corpus(root: str | Path, n_takes: dict[str, int], seed: int = 0, turns: int = 3) -> Path:
    """Write a GENEA-layout corpus under ``root`` with ``n_takes[split]`` takes per split."""
    root = Path(root)
    rng = np.random.default_rng(seed)
    for split, count in n_takes.items():
        out = {}
        for role in VOICES:
            out[role] = root / split / role
            for kind in ("bvh", "wav", "tsv"):
                (out[role] / kind).mkdir(parents=True, exist_ok=True)
        rows = ["prefix,main-agent_id,main-agent_has_fingers,interloctr_id,interloctr_has_fingers"]
        for i in range(count):
            prefix = f"{split}_2023_v0_{i:03d}"
            first = "main-agent" if rng.random() < 0.7 else "interloctr"
            other = "interloctr" if first == "main-agent" else "main-agent"
            seq = [
                Turn(first if k % 2 == 0 else other, utterance(rng, (1, 2) if k % 2 else (2, 3)))
                for k in range(turns)
            ]
            synthesize_take(seq, out, prefix, int(rng.integers(2**31)))
            rows.append(f"{prefix},1,fingers_incl,2,fingers_incl")
        (root / split / "metadata.csv").write_text("\n".join(rows) + "\n")
    return root
