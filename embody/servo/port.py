"""The SDK's PortHandler, waiting for the serial fd instead of spinning.

``dynamixel_sdk.PortHandler`` opens pyserial with ``timeout=0`` and its packet handlers call
``readPort`` in a tight loop until the reply is complete or the packet timeout passes: a whole core
while waiting for every reply. This subclass changes only how a read waits: when nothing is buffered it
blocks in ``select()`` on the fd until bytes arrive or the SDK's own packet deadline passes, then lets
pyserial read as before. Packet framing, CRC and timeouts stay the SDK's. It also uses the monotonic
clock (the SDK uses wall time, which can jump) and a per-port latency instead of the module global.
``reply_floor_ms``, while set, is the least any packet timeout may be (set-up transfers on a pty, whose
responder is a process that answers when it is scheduled; see ``embody.servo.latency``).
"""

from __future__ import annotations

import select
import time

from dynamixel_sdk import PortHandler
from dynamixel_sdk import port_handler as _sdk_port


class PolledPortHandler(PortHandler):
    """A ``PortHandler`` whose reads sleep in ``select`` until data or the packet deadline."""

    def __init__(self, port_name: str, latency_ms: float = _sdk_port.LATENCY_TIMER) -> None:
        super().__init__(port_name)
        self.latency_ms = float(latency_ms)
        self.waits = 0  # select() calls that actually slept: a cheap measure of waiting without spinning
        self.reply_floor_ms = 0.0  # while > 0: no packet timeout is shorter (DynamixelBus set-up transfers)

    def getCurrentTime(self) -> float:  # noqa: N802 - SDK naming
        return time.monotonic_ns() / 1_000_000.0

    def setPacketTimeout(self, packet_length: int) -> None:  # noqa: N802
        # The SDK's formula, with the adapter's latency timer instead of the LATENCY_TIMER global.
        self.packet_start_time = self.getCurrentTime()
        self.packet_timeout = max(
            self.tx_time_per_byte * packet_length + self.latency_ms * 2.0 + 2.0, self.reply_floor_ms
        )

    def remaining_s(self) -> float:
        """Seconds until the SDK's current packet deadline (0 when passed)."""
        left_ms = self.packet_timeout - (self.getCurrentTime() - self.packet_start_time)
        return max(0.0, left_ms / 1000.0)

    def readPort(self, length: int) -> bytes:  # noqa: N802
        ser = self.ser
        if ser.in_waiting == 0:
            timeout = self.remaining_s()
            if timeout > 0:
                self.waits += 1
                select.select([ser.fileno()], [], [], timeout)
        return ser.read(length)
