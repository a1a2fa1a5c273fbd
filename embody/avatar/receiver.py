"""A minimal VMC receiver that records every frame: for tests and for checking a stream by hand.

A plain UDP socket and python-osc's parser (not a threading OSC server, which would hand datagrams
to threads in any order): each datagram is one sender frame, kept whole, in arrival order.
``python -m embody.avatar.receiver --port 39539`` prints a line per second (frames, rate, bones).
"""

from __future__ import annotations

import argparse
import socket
import threading
import time
from dataclasses import dataclass, field

import numpy as np
from pythonosc.osc_bundle import OscBundle
from pythonosc.osc_message import OscMessage


@dataclass
class VMCFrame:
    """One received bundle: ``bones[name] = (position (3,), quaternion (4,) x y z w)``, Unity frame."""

    received: float  # time.monotonic() at arrival
    t: float | None = None  # /VMC/Ext/T
    root: tuple[np.ndarray, np.ndarray] | None = None
    bones: dict[str, tuple[np.ndarray, np.ndarray]] = field(default_factory=dict)
    blends: dict[str, float] = field(default_factory=dict)
    applied: bool = False
    ok: tuple | None = None
    addresses: list[str] = field(default_factory=list)


def _messages(dgram: bytes):
    if OscBundle.dgram_is_bundle(dgram):
        for content in OscBundle(dgram):
            if isinstance(content, OscBundle):
                yield from _messages(content.dgram)
            else:
                yield content
    else:
        yield OscMessage(dgram)


def parse_frame(dgram: bytes, received: float = 0.0) -> VMCFrame:
    frame = VMCFrame(received)
    for msg in _messages(dgram):
        a, p = msg.address, msg.params
        frame.addresses.append(a)
        if a == "/VMC/Ext/Bone/Pos":
            frame.bones[str(p[0])] = (np.array(p[1:4], float), np.array(p[4:8], float))
        elif a == "/VMC/Ext/Root/Pos":
            frame.root = (np.array(p[1:4], float), np.array(p[4:8], float))
        elif a == "/VMC/Ext/T":
            frame.t = float(p[0])
        elif a == "/VMC/Ext/Blend/Val":
            frame.blends[str(p[0])] = float(p[1])
        elif a == "/VMC/Ext/Blend/Apply":
            frame.applied = True
        elif a == "/VMC/Ext/OK":
            frame.ok = tuple(p)
    return frame


class VMCRecorder:
    """Listens on ``host:port`` (port 0: any free one, see ``.port``) in a background thread."""

    def __init__(self, host: str = "127.0.0.1", port: int = 0):
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 4 << 20)
        self.sock.bind((host, port))
        self.sock.settimeout(0.05)
        self.port = self.sock.getsockname()[1]
        self.frames: list[VMCFrame] = []
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name="vmc-recorder", daemon=True)

    def _run(self) -> None:
        while not self._stop.is_set():
            try:
                dgram = self.sock.recv(65536)
            except TimeoutError:
                continue
            except OSError:
                return
            self.frames.append(parse_frame(dgram, time.monotonic()))

    def start(self) -> VMCRecorder:
        self._thread.start()
        return self

    def wait_for(self, n: int, timeout: float = 5.0) -> bool:
        """Until ``n`` frames arrived (True) or ``timeout`` seconds passed (False)."""
        deadline = time.monotonic() + timeout
        while len(self.frames) < n and time.monotonic() < deadline:
            time.sleep(0.005)
        return len(self.frames) >= n

    def stop(self) -> None:
        self._stop.set()
        if self._thread.is_alive():
            self._thread.join(timeout=2.0)
        self.sock.close()

    def __enter__(self) -> VMCRecorder:
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.stop()


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description="Print what a VMC sender sends (frames per second, bones).")
    parser.add_argument("--host", default="127.0.0.1")
    parser.add_argument("--port", type=int, default=39539)
    args = parser.parse_args(argv)
    rec = VMCRecorder(args.host, args.port).start()
    print(f"listening on {args.host}:{rec.port}", flush=True)
    seen = 0
    try:
        while True:
            time.sleep(1.0)
            frames = rec.frames[seen:]
            seen += len(frames)
            if frames:
                last = frames[-1]
                mouth = last.blends.get("A")
                print(
                    f"{len(frames)} frames/s, T={last.t}, {len(last.bones)} bones"
                    + ("" if mouth is None else f", mouth A={mouth:.2f}"),
                    flush=True,
                )
    except KeyboardInterrupt:
        pass
    finally:
        rec.stop()
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
