"""The VMC sink: one OSC bundle per stream frame to a VMC receiver over UDP.

VMC (Virtual Motion Capture protocol, https://protocol.vmc.info/) is OSC over UDP; receivers
(VSeeFace, Warudo, VMagicMirror, EVMC4U in Unity, three-vrm pages through a bridge) listen on 39539 by
default. Each frame is one bundle, so a receiver never applies half a pose:

- ``/VMC/Ext/Root/Pos "root" px py pz qx qy qz qw``: the avatar's root (the talker's hips travel
  since the first frame; no rotation, the hips carry it),
- ``/VMC/Ext/Bone/Pos NAME px py pz qx qy qz qw`` per VRM bone (Unity ``HumanBodyBones`` names): local
  position in a rig of the talker's size and local rotation relative to the VRM T-pose,
- optionally ``/VMC/Ext/Blend/Val "A" v`` and ``/VMC/Ext/Blend/Apply`` (mouth from the speech envelope),
- ``/VMC/Ext/OK 1 3 0 1`` (model loaded, calibrated, normal mode, tracking) and ``/VMC/Ext/T t``
  (stream time, seconds since the stream's start).

All of it in Unity's left-handed frame (``embody.avatar.handedness``). python-osc's
``OscBundleBuilder`` lays the bundle out once; each frame overwrites only the varying floats
(byte-identical to the builder's output, see ``bundle``). The sink does no scheduling of its own:
the streamer's loop calls ``open()``, ``send(frame_index, t)`` once per tick and ``close()``.
UDP never waits for the receiver: the socket is non-blocking and connected, so a receiver that is
gone shows up as ``ECONNREFUSED`` on a later send, which is counted and skipped, never waited on.
"""

from __future__ import annotations

import errno
import socket
import time
from collections import deque
from dataclasses import dataclass, field

import numpy as np
from pythonosc.osc_bundle_builder import IMMEDIATELY, OscBundleBuilder
from pythonosc.osc_message_builder import OscMessageBuilder

from embody.avatar.errors import AvatarTargetError
from embody.avatar.handedness import to_unity_position, to_unity_quaternion
from embody.avatar.mouth import MouthTrack
from embody.avatar.vrm import VRMAnimation, unity_bone_name

DEFAULT_HOST = "127.0.0.1"
DEFAULT_PORT = 39539  # the VMC receivers' default port
MOUTH_BLEND = "A"  # VRM 0.x blend shape preset (VRM 1.0 "aa"); receivers map it


@dataclass
class VMCStats:
    """What happened to the datagrams: receivers are not required to exist, so nothing here is fatal."""

    sent: int = 0
    refused: int = 0  # ECONNREFUSED: nothing listens at the target (yet, or any more)
    dropped: int = 0  # the socket buffer was full (non-blocking send would have waited)
    errors: int = 0  # any other OSError of sendto (network down, ...)
    last_error: str | None = None
    send_ms: deque[float] = field(default_factory=lambda: deque(maxlen=100_000), repr=False)  # the latest

    def as_dict(self) -> dict:
        ms = np.asarray(self.send_ms) if self.send_ms else np.zeros(1)
        return {
            "sent": self.sent,
            "refused": self.refused,
            "dropped": self.dropped,
            "errors": self.errors,
            "last_error": self.last_error,
            "send_ms": {"p50": float(np.percentile(ms, 50)), "max": float(ms.max())},
        }


def parse_target(text: str) -> tuple[str, int]:
    """``"HOST:PORT"``, ``":PORT"`` or ``"HOST"`` (port 39539); IPv6 as ``[::1]:39539``."""
    text = text.strip()
    if text.startswith("["):
        host, _, rest = text[1:].partition("]")
        port_text = rest[1:] if rest.startswith(":") else ""
    elif text.count(":") == 1:
        host, port_text = text.split(":")
    else:
        host, port_text = text, ""
    port = check_port(port_text, f"VMC target {text!r}") if port_text else DEFAULT_PORT
    return host or DEFAULT_HOST, port


def check_port(value: object, what: str) -> int:
    try:
        port = int(str(value))
    except ValueError:
        raise AvatarTargetError(f"{what}: port {value!r} is not a number; expected 1-65535") from None
    if not 1 <= port <= 65535:
        raise AvatarTargetError(f"{what}: port {port} is out of range; expected 1-65535")
    return port


class VMCSink:
    """Streams a ``VRMAnimation`` to one VMC receiver; driven by the streamer (``open/send/close``)."""

    name = "avatar"

    def __init__(
        self,
        animation: VRMAnimation,
        host: str = DEFAULT_HOST,
        port: int = DEFAULT_PORT,
        *,
        mouth: MouthTrack | None = None,
        mouth_blend: str = MOUTH_BLEND,
        bind_port: int | None = None,
        root_motion: bool = True,
    ) -> None:
        self.animation = animation
        self.host = host
        self.port = check_port(port, f"VMC target {host}")
        self.bind_port = None if bind_port is None else check_port(bind_port, "local VMC port")
        self.mouth = mouth
        self.mouth_blend = str(mouth_blend)
        self.stats = VMCStats()
        self._sock: socket.socket | None = None
        self.address: tuple | None = None
        a = animation
        self._names = [unity_bone_name(b) for b in a.bones]
        hips = a.hips_position
        origin = np.array([hips[0, 0], a.hips_rest[1], hips[0, 2]])
        root = hips - origin if root_motion else np.zeros_like(hips)
        self._root = to_unity_position(root).astype(np.float32)
        offsets = a.offsets.copy()
        offsets[0, [0, 2]] = 0.0  # the hips' height only: the root carries where the talker stands
        self._positions = to_unity_position(offsets).astype(np.float32)
        self._quats = to_unity_quaternion(a.local_quats).astype(np.float32)
        self._template: np.ndarray | None = None
        self._slots: np.ndarray | None = None

    # ----------------------------------------------------------------------------- the sink interface
    def open(self) -> None:
        """Resolve the target and make the socket; a bad target is an ``AvatarTargetError`` (exit 2).

        Opening an open sink does nothing (a command may open it early to fail before streaming)."""
        if self._sock is not None:
            return
        where = f"VMC target {self.host}:{self.port}"
        try:
            infos = socket.getaddrinfo(self.host, self.port, type=socket.SOCK_DGRAM)
        except socket.gaierror as exc:
            raise AvatarTargetError(f"{where}: cannot resolve host {self.host!r} ({exc.strerror})") from None
        except UnicodeError:
            raise AvatarTargetError(f"{where}: {self.host!r} is not a valid host name") from None
        family, _, proto, _, address = infos[0]
        sock = socket.socket(family, socket.SOCK_DGRAM, proto)
        try:
            if self.bind_port is not None:
                local = "::" if family == socket.AF_INET6 else "0.0.0.0"
                try:
                    sock.bind((local, self.bind_port))
                except OSError as exc:
                    if exc.errno == errno.EADDRINUSE:
                        raise AvatarTargetError(
                            f"local VMC port {self.bind_port} is already in use by another program; "
                            f"pick another --bind-port or leave it out"
                        ) from None
                    raise AvatarTargetError(f"local VMC port {self.bind_port}: {exc.strerror}") from None
            sock.setblocking(False)
            try:
                # A connected UDP socket sends nothing by connecting, but lets the kernel report an
                # absent receiver (ICMP port unreachable) as ECONNREFUSED on a later send.
                sock.connect(address)
            except OSError as exc:
                raise AvatarTargetError(f"{where}: cannot send there ({exc.strerror})") from None
        except BaseException:
            sock.close()
            raise
        self._sock = sock
        self.address = address

    def send(self, frame_index: int, t: float, pose: object = None) -> bool:
        """Send animation frame ``frame_index`` (clamped to the clip) stamped with stream time ``t`` (s).

        The animation must be at the stream's rate (frame i is due at ``t = i / rate``); the mouth
        follows the frame, so it stays with the motion and the audio. ``pose`` (the robot goal the
        streamer put on its bus) is not used: the avatar carries the human motion itself. Returns
        whether the datagram left; never blocks, never raises because of the receiver.
        """
        if self._sock is None:
            raise RuntimeError("VMCSink.send before open()")
        k = min(max(int(frame_index), 0), self.animation.n_frames - 1)
        dgram = self.bundle(k, t)
        t0 = time.perf_counter()
        try:
            self._sock.send(dgram)
        except ConnectionRefusedError:
            self.stats.refused += 1
            return False
        except BlockingIOError:
            self.stats.dropped += 1
            return False
        except OSError as exc:
            self.stats.errors += 1
            self.stats.last_error = f"{errno.errorcode.get(exc.errno or 0, exc.errno)}: {exc.strerror}"
            return False
        finally:
            self.stats.send_ms.append((time.perf_counter() - t0) * 1e3)
        self.stats.sent += 1
        return True

    def close(self) -> None:
        if self._sock is not None:
            self._sock.close()
            self._sock = None

    def __enter__(self) -> VMCSink:
        self.open()
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    # ------------------------------------------------------------------------------------ the wire
    def bundle(self, k: int, t: float) -> bytes:
        """The OSC bundle of frame ``k`` at stream time ``t``: python-osc's bytes, in ~20 us.

        Every frame's bundle has the same layout (same messages, same names, fixed-size floats), so
        python-osc builds it once (``reference_bundle``) and each frame only overwrites the varying
        floats (root position, bone rotations, mouth, time) in a copy; the tests check the result
        is byte for byte what python-osc's ``OscBundleBuilder`` makes for that frame. Building with
        the builder itself costs ~1-2 ms a frame, a real share of a small robot computer's tick.
        """
        if self._template is None:
            self._template, self._slots = self._layout()
        values = [self._root[k], self._quats[k].reshape(-1)]
        if self.mouth is not None:
            values.append([self.mouth.value_at(k / self.animation.fps)])
        values.append([t])
        floats = np.concatenate(values).astype(">f4").view(np.uint8)
        buf = self._template.copy()
        buf[self._slots] = floats
        return buf.tobytes()

    def reference_bundle(self, k: int, t: float) -> bytes:
        """Frame ``k`` built message by message with python-osc (the reference for ``bundle``)."""
        return self._build(k, t)[0]

    def _build(self, k: int, t: float) -> tuple[bytes, list[int]]:
        """(bundle, byte offset of every varying float) of frame ``k``, with python-osc's builders."""
        bundle = OscBundleBuilder(IMMEDIATELY)
        messages = []  # (message, (bytes from its end to its first varying float, how many vary))
        root = self._root[k]
        messages.append((_message("/VMC/Ext/Root/Pos", "root", *root, 0.0, 0.0, 0.0, 1.0), (28, 3)))
        pos, quat = self._positions, self._quats[k]
        for b, name in enumerate(self._names):
            messages.append((_message("/VMC/Ext/Bone/Pos", name, *pos[b], *quat[b]), (16, 4)))
        if self.mouth is not None:
            opening = self.mouth.value_at(k / self.animation.fps)
            messages.append((_message("/VMC/Ext/Blend/Val", self.mouth_blend, opening), (4, 1)))
            messages.append((_message("/VMC/Ext/Blend/Apply"), (0, 0)))
        messages.append((_message("/VMC/Ext/OK", 1, 3, 0, 1), (0, 0)))
        messages.append((_message("/VMC/Ext/T", float(t)), (4, 1)))
        slots: list[int] = []
        offset = 16  # "#bundle\0" + 8-byte time tag
        for msg, (from_end, count) in messages:
            bundle.add_content(msg)
            end = offset + 4 + msg.size  # each element: int32 size, then the message
            slots += [end - from_end + 4 * i + j for i in range(count) for j in range(4)]
            offset = end
        return bundle.build().dgram, slots

    def _layout(self) -> tuple[np.ndarray, np.ndarray]:
        dgram, slots = self._build(0, 0.0)
        return np.frombuffer(dgram, dtype=np.uint8).copy(), np.asarray(slots, dtype=np.intp)


def _message(address: str, *args: object):
    builder = OscMessageBuilder(address)
    for a in args:
        if isinstance(a, str):
            builder.add_arg(a, OscMessageBuilder.ARG_TYPE_STRING)
        elif isinstance(a, int | np.integer) and not isinstance(a, bool):
            builder.add_arg(int(a), OscMessageBuilder.ARG_TYPE_INT)
        else:
            builder.add_arg(float(a), OscMessageBuilder.ARG_TYPE_FLOAT)
    return builder.build()
