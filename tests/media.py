"""What an mp4 holds, read from ``ffmpeg -i`` (imageio-ffmpeg's own binary): size, fps, duration, streams."""

from __future__ import annotations

import re
import subprocess
from dataclasses import dataclass
from pathlib import Path


@dataclass
class Probe:
    duration_s: float
    video_codec: str
    width: int
    height: int
    fps: float
    audio_codec: str | None


def probe(path: str | Path) -> Probe:
    import imageio_ffmpeg

    text = subprocess.run([imageio_ffmpeg.get_ffmpeg_exe(), "-hide_banner", "-i", str(path)],
                          capture_output=True, text=True, timeout=60).stderr
    h, m, s = re.search(r"Duration: (\d+):(\d+):([\d.]+)", text).groups()
    video = re.search(r"Stream #\d+:\d+.*?: Video: (\w+).*?, (\d+)x(\d+)[ ,].*?, ([\d.]+) fps", text)
    audio = re.search(r"Stream #\d+:\d+.*?: Audio: (\w+)", text)
    assert video, text
    return Probe(int(h) * 3600 + int(m) * 60 + float(s), video.group(1), int(video.group(2)),
                 int(video.group(3)), float(video.group(4)), audio.group(1) if audio else None)
