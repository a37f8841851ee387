"""Who was talking discovery when a process stalled: the RTPS packets on the loopback.

Fast DDS sends its discovery traffic (participant announcements, endpoint data,
heartbeats and acknowledgements of the built-in endpoints) over UDP even where user
data goes through shared memory, so a raw packet socket on ``lo`` sees all of it
without touching any process of the loop (root only). ``python -m
bench.investigations.rtps_sniff OUT SECONDS`` writes one line per packet:
CLOCK_MONOTONIC time (s), UDP source and destination port, the sender's GUID prefix
(hex) and its submessages (``DP`` participant data, ``DW``/``DR`` endpoint data,
``HB``, ``AN``, ``DST``, ``TS``, ...).

:class:`Discovery` then tells, for a stall onset, the age of the youngest participant
that sent a packet just before it, and how often that happens at any time (the chance
level): ``bench.investigations.stalls --sniff`` reports both.
"""
from __future__ import annotations

import argparse
import bisect
from dataclasses import dataclass
from pathlib import Path
import signal
import socket
import struct
import sys
import time

_ETH_P_ALL = 0x0003
SUBMESSAGES = {0x15: 'D', 0x16: 'DF', 0x07: 'HB', 0x06: 'AN', 0x08: 'GAP', 0x09: 'TS',
               0x0e: 'DST', 0x12: 'NF', 0x13: 'HBF'}
BUILTIN_WRITERS = {0x000100c2: 'P', 0x000003c2: 'W', 0x000004c2: 'R'}  # DATA(p), (w), (r)


@dataclass(frozen=True)
class Packet:
    t: float        # CLOCK_MONOTONIC, s
    sport: int
    dport: int
    prefix: str     # the sender's GUID prefix, hex
    size: int       # RTPS bytes
    kinds: str      # submessages, comma-separated


def parse_frame(frame: bytes, t: float) -> Packet | None:
    """The RTPS packet in an Ethernet frame captured on ``lo`` at ``t``; None for any
    other frame (not IPv4, not UDP, not RTPS, truncated)."""
    if len(frame) < 14 + 20 + 8 + 20 or frame[12:14] != b'\x08\x00' or frame[23] != 17:
        return None
    udp = frame[14 + (frame[14] & 15) * 4:]
    if len(udp) < 8 + 20 or udp[8:12] != b'RTPS':
        return None
    sport, dport = struct.unpack('!HH', udp[:4])
    rtps = udp[8:]
    at, kinds = 20, []
    while at + 4 <= len(rtps):
        sid, flags = rtps[at], rtps[at + 1]
        (n,) = struct.unpack(('<' if flags & 1 else '>') + 'H', rtps[at + 2:at + 4])
        kind = SUBMESSAGES.get(sid, f'{sid:#04x}')
        if sid == 0x15 and at + 16 <= len(rtps):
            kind += BUILTIN_WRITERS.get(struct.unpack('>I', rtps[at + 12:at + 16])[0], '')
        kinds.append(kind)
        if n == 0:  # the last submessage runs to the end
            break
        at += 4 + n
    return Packet(t, sport, dport, rtps[8:20].hex(), len(rtps), ','.join(kinds))


def sniff(out: Path, seconds: float, iface: str = 'lo') -> int:
    """Log every RTPS packet on ``iface`` for ``seconds`` into ``out``; the count.

    Raises:
        PermissionError: not root (a packet socket needs CAP_NET_RAW).
    """
    sock = socket.socket(socket.AF_PACKET, socket.SOCK_RAW, socket.ntohs(_ETH_P_ALL))
    sock.bind((iface, 0))
    sock.settimeout(0.2)
    n = 0
    end = time.monotonic() + seconds
    with sock, open(out, 'w', encoding='ascii') as fh:
        while time.monotonic() < end:
            try:
                frame, addr = sock.recvfrom(65535)
            except socket.timeout:
                continue
            if addr[2] == socket.PACKET_OUTGOING:  # lo shows each packet leaving and arriving
                continue
            p = parse_frame(frame, time.monotonic())
            if p is not None:
                fh.write(f'{p.t:.6f} {p.sport} {p.dport} {p.prefix} {p.size} {p.kinds}\n')
                n += 1
    return n


def read_log(path: Path) -> list[Packet]:
    """The packets of a log :func:`sniff` wrote."""
    out = []
    for line in Path(path).read_text(encoding='ascii').splitlines():
        t, sport, dport, prefix, size, kinds = line.split()
        out.append(Packet(float(t), int(sport), int(dport), prefix, int(size), kinds))
    return out


class Discovery:
    """The packets of a log in time order, asked who was talking before an instant."""

    def __init__(self, packets: list[Packet]) -> None:
        self.packets = sorted(packets, key=lambda p: p.t)
        self._t = [p.t for p in self.packets]
        self._first: dict[str, float] = {}
        for p in self.packets:
            self._first.setdefault(p.prefix, p.t)

    def youngest_sender(self, onset: float, before: float = 0.08,
                        after: float = 0.005) -> float | None:
        """Age (s) at ``onset`` of the youngest participant (by its first packet) that
        sent a packet within [onset - before, onset + after]; None if none did."""
        i = bisect.bisect_left(self._t, onset - before)
        j = bisect.bisect_right(self._t, onset + after)
        ages = [onset - self._first[p.prefix] for p in self.packets[i:j]]
        return min(ages) if ages else None

    def share_young(self, times: list[float], young: float) -> float:
        """The share of ``times`` at which :meth:`youngest_sender` is below ``young`` s:
        the chance level for stall onsets."""
        hits = [a for a in map(self.youngest_sender, times) if a is not None and a < young]
        return len(hits) / len(times) if times else float('nan')


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog='python -m bench.investigations.rtps_sniff',
                                     description=__doc__.split('\n')[0])
    parser.add_argument('out', type=Path, help='the packet log to write')
    parser.add_argument('seconds', type=float, help='how long to listen (s)')
    args = parser.parse_args(argv)
    for sig in (signal.SIGINT, signal.SIGTERM):  # end cleanly: the log is closed whole
        signal.signal(sig, lambda signum, frame: sys.exit(0))
    print(sniff(args.out, args.seconds), 'packets')
    return 0


if __name__ == '__main__':
    sys.exit(main())
