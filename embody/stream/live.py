"""Frames that arrive while the robot plays them (``perform --live``): a feed and its frame source.

A producer thread (network, online retargeting, validation) pushes validated blocks into a ``Feed``;
``LiveFrames`` is the ``FrameSource`` the one ``Streamer`` loop plays them from: frame i is due at frame
0's instant + i dt on the audio's clock; a frame not there in time holds the last goal (and is dropped
when it comes late), so speech and motion stay together. The producer's error, no first frame within
``first_timeout_s`` or no new frame for ``stall_timeout_s`` stop the robot with the loop's abort (hold,
ramp to rest).
"""

from __future__ import annotations

import threading
import time
from collections.abc import Callable

import numpy as np

from embody.stream.streamer import StreamAbort


class Feed:
    """Validated frames from the producer thread to the streaming loop (never blocks the loop)."""

    def __init__(self) -> None:
        self.frames: list[np.ndarray] = []
        self.lock = threading.Lock()
        self.done = False
        self.error: BaseException | None = None
        self.first = threading.Event()  # first frames, the end, or an error
        self.last_arrival = time.monotonic()

    def push(self, block: np.ndarray) -> None:
        with self.lock:
            self.frames.extend(block)
            self.last_arrival = time.monotonic()
        self.first.set()

    def finish(self, error: BaseException | None = None) -> None:
        """No more frames; ``error``: why not (the loop aborts once the frames before it are played)."""
        with self.lock:
            self.error = error
            self.done = True
        self.first.set()

    def get(self, i: int) -> np.ndarray | None:
        with self.lock:
            return self.frames[i] if i < len(self.frames) else None

    def count(self) -> int:
        with self.lock:
            return len(self.frames)


class LiveFrames:
    """The ``FrameSource`` over a ``Feed``. ``on_open`` runs once the bus holds the present pose (it
    starts the producer: the request goes out when the robot is ready)."""

    def __init__(
        self,
        feed: Feed,
        *,
        stall_timeout_s: float = 10.0,
        first_timeout_s: float = 120.0,
        on_open: Callable[[], None] | None = None,
    ) -> None:
        self.feed = feed
        self.stall_timeout_s = float(stall_timeout_s)
        self.first_timeout_s = float(first_timeout_s)
        self.on_open = on_open

    def start(self) -> np.ndarray:
        if self.on_open is not None:
            self.on_open()
        if not self.feed.first.wait(self.first_timeout_s):
            raise StreamAbort(f"no motion from the server within {self.first_timeout_s:g} s")
        self._check(0)
        first = self.feed.get(0)
        if first is None:  # finished cleanly without a frame
            raise StreamAbort("the server sent no motion")
        return first

    def _check(self, i: int) -> None:
        err = self.feed.error
        if err is not None and i >= self.feed.count():  # frames already validated still play
            raise StreamAbort(str(err).splitlines()[0] if str(err) else type(err).__name__)

    def done(self, i: int) -> bool:
        self._check(i)
        return self.feed.done and i >= self.feed.count()

    def frame(self, i: int) -> np.ndarray | None:
        target = self.feed.get(i)
        if target is None and time.monotonic() - self.feed.last_arrival > self.stall_timeout_s:
            raise StreamAbort(f"no motion from the server for {self.stall_timeout_s:g} s")
        return target
