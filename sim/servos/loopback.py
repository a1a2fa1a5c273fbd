"""The emulator in this process, behind a dynamixel-sdk port object instead of a pty.

:class:`LoopbackPort` is a ``PortHandler`` (embody's select-waiting one, so packet timeouts and latency
are the driver's) whose wire is a :class:`~sim.servos.bus.Bus`: every byte the SDK writes is parsed and
handled at once, on the bus's own clock, and the status packets wait to be read. No thread, no pty,
no wire timing: the bus's clock alone sets the servos' time (their motion, timed faults), so a test can
run it on the streamer's simulated clock (``embody.stream.schedule.SimulatedClock``) and stream seconds
of motion in a fraction of that. Faults work as on the pty server except ``late`` (no reply is late
here).
For timing (jitter, wire time, a separate process) use :class:`~sim.servos.server.SimulatedBus` or
``sim.servos.runner.start_process``.
"""

from __future__ import annotations

import errno
import time

from embody.servo.port import PolledPortHandler
from sim.servos import packets as P
from sim.servos.bus import Bus


class LoopbackPort(PolledPortHandler):
    """A dynamixel-sdk port wired straight to ``bus``; a ``vanish`` fault makes it raise as a lost device."""

    def __init__(self, bus: Bus, port_name: str = "loopback", latency_ms: float = 1.0) -> None:
        super().__init__(port_name, latency_ms)
        self.bus = bus
        self._parser = P.make_parser(bus.protocol)
        self._rx = bytearray()
        bus.on_vanish = self._rx.clear

    def _alive(self) -> None:
        if self.bus.vanished:
            self.is_open = False
            raise OSError(errno.ENODEV, f"{self.port_name}: device vanished")

    # --- the PortHandler methods the SDK and embody's driver use -----------------------------------
    def setupPort(self, cflag_baud: int) -> bool:  # noqa: N802 - SDK naming
        self._alive()
        self.is_open = True
        self._rx.clear()
        self.tx_time_per_byte = (1000.0 / self.baudrate) * 10.0
        return True

    def closePort(self) -> None:  # noqa: N802
        self.is_open = False

    def clearPort(self) -> None:  # noqa: N802
        self._rx.clear()

    def getBytesAvailable(self) -> int:  # noqa: N802
        self._alive()
        return len(self._rx)

    def writePort(self, packet) -> int:  # noqa: N802
        self._alive()
        data = bytes(packet)
        now = self.bus.clock()
        for pkt in self._parser.feed(data):
            for reply in self.bus.handle(pkt, now):
                self._rx += reply.data
        self._alive()  # a vanish fault fires inside handle()
        return len(data)

    def readPort(self, length: int) -> bytes:  # noqa: N802
        self._alive()
        if not self._rx:
            self.bus.tick()  # due faults fire between packets, as on the pty server
            self._alive()
            # Nothing can arrive later (replies are built at once): wait out the SDK's deadline as a
            # silent wire would, so timeouts cost what they cost on hardware.
            left = self.remaining_s()
            if left > 0:
                self.waits += 1
                time.sleep(left + 1e-4)
            return b""
        out = bytes(self._rx[:length])
        del self._rx[:length]
        return out


__all__ = ["LoopbackPort"]
