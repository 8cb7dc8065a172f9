"""Which IP sockets a process holds, from /proc (Linux), for the loopback checks."""

from __future__ import annotations

import os
import socket
import struct
from pathlib import Path
from typing import NamedTuple


class Sock(NamedTuple):
    proto: str
    local: str
    port: int
    remote: str


def _inodes(pid: int) -> set[str]:
    inodes = set()
    fd_dir = Path(f"/proc/{pid}/fd")
    for fd in fd_dir.iterdir():
        try:
            target = os.readlink(fd)
        except OSError:
            continue
        if target.startswith("socket:["):
            inodes.add(target[8:-1])
    return inodes


def _addr4(hexaddr: str) -> str:
    return socket.inet_ntoa(struct.pack("<I", int(hexaddr, 16)))


def _addr6(hexaddr: str) -> str:
    raw = bytes.fromhex(hexaddr)
    words = b"".join(raw[i : i + 4][::-1] for i in range(0, 16, 4))
    return socket.inet_ntop(socket.AF_INET6, words)


def process_sockets(pid: int) -> list[Sock]:
    """Every UDP/TCP socket (v4 and v6) the process holds."""
    inodes = _inodes(pid)
    found = []
    for proto, v6 in (("udp", False), ("tcp", False), ("udp6", True), ("tcp6", True)):
        table = Path(f"/proc/{pid}/net/{proto}")
        for line in table.read_text().splitlines()[1:]:
            fields = line.split()
            if fields[9] not in inodes:
                continue
            local, lport = fields[1].split(":")
            remote, _ = fields[2].split(":")
            conv = _addr6 if v6 else _addr4
            found.append(Sock(proto, conv(local), int(lport, 16), conv(remote)))
    return found


def non_loopback(socks: list[Sock]) -> list[Sock]:
    """Sockets bound or connected anywhere but 127.0.0.0/8 (or ::1)."""
    bad = []
    for s in socks:
        for addr in (s.local, s.remote):
            if addr in ("0.0.0.0", "::") and addr == s.remote:
                continue  # unconnected socket: remote is the wildcard
            if not (addr.startswith("127.") or addr == "::1"):
                bad.append(s)
                break
    return bad
