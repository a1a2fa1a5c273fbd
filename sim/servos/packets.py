"""Dynamixel wire framing, seen from the servo's side: CRC-16, byte stuffing, checksums, stream parsers.

Both parsers are incremental and depend only on the bytes, never on how they were split into reads
(a property test checks this): a servo's UART sees a byte stream, not packets. On a bad CRC or checksum
the parser reports the damaged packet and resumes scanning just after its header, so a valid packet
that follows garbage or a truncated packet is still found. A partial packet whose rest never comes is
dropped by :meth:`expire` (the server calls it after an idle gap, like the firmware's receive timeout).
"""

from __future__ import annotations

import functools
from dataclasses import dataclass

HEADER2 = b"\xff\xff\xfd\x00"
HEADER1 = b"\xff\xff"
BROADCAST_ID = 0xFE
MAX_ID = 0xFC
STATUS = 0x55
MAX_PARAMS = 1024  # longest parameter block accepted; longer declared lengths are treated as noise
KNOWN_PACKETS, KNOWN_MAX_BYTES = 256, 64  # the parser remembers this many valid packets up to this long


def _make_crc_table() -> list[int]:
    table = []
    for i in range(256):
        crc = i << 8
        for _ in range(8):
            crc = ((crc << 1) ^ 0x8005) if crc & 0x8000 else (crc << 1)
        table.append(crc & 0xFFFF)
    return table


_CRC_TABLE = _make_crc_table()


def crc16(data: bytes | bytearray, crc: int = 0) -> int:
    """CRC-16/BUYPASS (poly 0x8005, init 0, not reflected) as Protocol 2.0 uses it."""
    table = _CRC_TABLE
    for b in data:
        crc = ((crc << 8) ^ table[((crc >> 8) ^ b) & 0xFF]) & 0xFFFF
    return crc


def stuff(body: bytes) -> bytes:
    """Insert an extra 0xFD after every ``FF FF FD`` in the instruction/parameter region."""
    if b"\xff\xff\xfd" not in body:
        return bytes(body)
    out = bytearray()
    i, n = 0, len(body)
    while i < n:
        out.append(body[i])
        if i >= 2 and body[i] == 0xFD and body[i - 1] == 0xFF and body[i - 2] == 0xFF:
            out.append(0xFD)
        i += 1
    return bytes(out)


def unstuff(body: bytes) -> bytes:
    """Remove the stuffing byte that follows each ``FF FF FD``."""
    if b"\xff\xff\xfd\xfd" not in body:
        return bytes(body)
    out = bytearray()
    i, n = 0, len(body)
    while i < n:
        out.append(body[i])
        if body[i] == 0xFD and i >= 2 and body[i - 1] == 0xFF and body[i - 2] == 0xFF and i + 1 < n \
                and body[i + 1] == 0xFD:
            i += 1  # skip the stuffed 0xFD
        i += 1
    return bytes(out)


def packet2(dxl_id: int, instruction: int, params: bytes = b"", *, stuffing: bool = True) -> bytes:
    """A complete Protocol 2.0 packet (instruction or, with ``instruction=0x55``, status)."""
    return _packet2(dxl_id, instruction, bytes(params), stuffing)


@functools.lru_cache(maxsize=1024)
def _packet2(dxl_id: int, instruction: int, params: bytes, stuffing: bool) -> bytes:
    # cached: a servo at rest sends the same status packets over and over (the CRC is a Python loop)
    body = bytes([instruction]) + params
    if stuffing:
        body = stuff(body)
    length = len(body) + 2
    head = HEADER2 + bytes([dxl_id, length & 0xFF, length >> 8])
    raw = head + body
    c = crc16(raw)
    return raw + bytes([c & 0xFF, c >> 8])


def status2(dxl_id: int, error: int, params: bytes = b"") -> bytes:
    return packet2(dxl_id, STATUS, bytes([error & 0xFF]) + bytes(params))


def checksum1(data: bytes | bytearray) -> int:
    return (~sum(data)) & 0xFF


def packet1(dxl_id: int, instruction_or_error: int, params: bytes = b"") -> bytes:
    """A Protocol 1.0 packet: ``FF FF ID LEN INST|ERR params CHK``."""
    body = bytes([dxl_id, len(params) + 2, instruction_or_error]) + bytes(params)
    return HEADER1 + body + bytes([checksum1(body)])


@dataclass(frozen=True)
class Packet:
    """One instruction packet as a servo decodes it. ``ok`` False: the CRC/checksum did not match."""

    protocol: float
    id: int
    instruction: int
    params: bytes
    raw: bytes
    ok: bool = True


class Parser2:
    """Incremental Protocol 2.0 instruction-packet parser (any split of the stream, same packets)."""

    protocol = 2.0

    def __init__(self) -> None:
        self.buf = bytearray()
        self._known: dict[bytes, Packet] = {}  # valid packets seen before, by their bytes

    def feed(self, data: bytes) -> list[Packet]:
        self.buf += data
        out: list[Packet] = []
        buf = self.buf
        while True:
            i = buf.find(b"\xff\xff\xfd")
            if i < 0:
                # keep a possible header start at the end
                keep = 2 if buf.endswith(b"\xff\xff") else 1 if buf.endswith(b"\xff") else 0
                del buf[: len(buf) - keep]
                break
            if i:
                del buf[:i]
            if len(buf) < 4:
                break
            if buf[3] != 0x00:  # FF FF FD FD is stuffing, anything else is not a header
                del buf[:3]
                continue
            if len(buf) < 7:
                break
            length = buf[5] | (buf[6] << 8)
            if length < 3 or length > MAX_PARAMS + 3 or buf[4] in (0xFD, 0xFF):
                del buf[:3]
                continue
            total = 7 + length
            if len(buf) < total:
                break
            raw = bytes(buf[:total])
            known = self._known.get(raw)
            if known is not None:  # the host repeats its requests (pings, the same sync read each tick)
                out.append(known)
                del buf[:total]
                continue
            crc = raw[-2] | (raw[-1] << 8)
            if crc16(raw[:-2]) != crc:
                out.append(Packet(2.0, raw[4], raw[7], b"", raw, ok=False))
                del buf[:4]  # resume after this header: a real packet may hide inside
                continue
            body = unstuff(raw[7:-2])
            pkt = Packet(2.0, raw[4], body[0], bytes(body[1:]), raw)
            if total <= KNOWN_MAX_BYTES:
                if len(self._known) >= KNOWN_PACKETS:
                    self._known.clear()
                self._known[raw] = pkt  # a Packet is immutable: sharing it is safe
            out.append(pkt)
            del buf[:total]
        return out

    @property
    def pending(self) -> int:
        return len(self.buf)

    def expire(self) -> list[Packet]:
        """Drop a partial packet whose remaining bytes never came (receive timeout); returns any packet
        found in what was buffered behind its header."""
        if len(self.buf) >= 3 and self.buf.startswith(b"\xff\xff\xfd"):
            del self.buf[:3]
            return self.feed(b"")
        self.buf.clear()
        return []


class Parser1:
    """Incremental Protocol 1.0 instruction-packet parser."""

    protocol = 1.0

    def __init__(self) -> None:
        self.buf = bytearray()

    def feed(self, data: bytes) -> list[Packet]:
        self.buf += data
        out: list[Packet] = []
        buf = self.buf
        while True:
            i = buf.find(b"\xff\xff")
            if i < 0:
                keep = 1 if buf.endswith(b"\xff") else 0
                del buf[: len(buf) - keep]
                break
            if i:
                del buf[:i]
            if len(buf) < 4:
                break
            if buf[2] == 0xFF:  # FF FF FF ...: the header starts one byte later
                del buf[:1]
                continue
            length = buf[3]
            if length < 2:
                del buf[:2]
                continue
            total = 4 + length
            if len(buf) < total:
                break
            raw = bytes(buf[:total])
            if checksum1(raw[2:-1]) != raw[-1]:
                out.append(Packet(1.0, raw[2], raw[4], b"", raw, ok=False))
                del buf[:2]
                continue
            out.append(Packet(1.0, raw[2], raw[4], raw[5:-1], raw))
            del buf[:total]
        return out

    @property
    def pending(self) -> int:
        return len(self.buf)

    def expire(self) -> list[Packet]:
        if len(self.buf) >= 2 and self.buf.startswith(b"\xff\xff"):
            del self.buf[:2]
            return self.feed(b"")
        self.buf.clear()
        return []


def make_parser(protocol: float) -> Parser1 | Parser2:
    return Parser2() if float(protocol) >= 2.0 else Parser1()
