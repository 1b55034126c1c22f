"""The IP sockets a process has bound, read from Linux (/proc) and, where installed, from `ss`."""

from __future__ import annotations

import ipaddress
import re
import shutil
import subprocess
from pathlib import Path

__all__ = ['proc_sockets', 'ss_sockets', 'shared_memory_ports']

_TABLES = ('udp', 'udp6', 'tcp', 'tcp6')


def _socket_inodes(pid: int) -> set[int]:
    inodes = set()
    for fd in Path(f'/proc/{pid}/fd').iterdir():
        try:
            target = fd.readlink().as_posix()
        except OSError:  # closed meanwhile
            continue
        match = re.fullmatch(r'socket:\[(\d+)\]', target)
        if match:
            inodes.add(int(match.group(1)))
    return inodes


def _address(hex_address: str) -> str:
    """/proc/net/* ``ADDR:PORT`` (address in host byte order per 32-bit word) as text."""
    address, _port = hex_address.split(':')
    raw = bytes.fromhex(address)
    words = b''.join(raw[i:i + 4][::-1] for i in range(0, len(raw), 4))
    return str(ipaddress.ip_address(words))


def proc_sockets(pid: int) -> list[tuple[str, str, int]]:
    """(table, local address, local port) of every UDP/TCP socket open in process ``pid``."""
    inodes = _socket_inodes(pid)
    found = []
    for table in _TABLES:
        lines = Path(f'/proc/{pid}/net/{table}').read_text().splitlines()[1:]
        for line in lines:
            fields = line.split()
            if int(fields[9]) in inodes:
                found.append((table, _address(fields[1]), int(fields[1].split(':')[1], 16)))
    return found


def ss_sockets(pid: int) -> list[tuple[str, str, int]] | None:
    """(udp|tcp, local address, port) of ``pid``'s sockets as `ss -uanp/-tanp` lists them.

    None when `ss` is not installed.
    """
    if shutil.which('ss') is None:
        return None
    found = []
    for proto, flag in (('udp', '-uanpH'), ('tcp', '-tanpH')):
        out = subprocess.run(['ss', flag], capture_output=True, text=True, check=True).stdout
        for line in out.splitlines():
            if f'pid={pid},' not in line:
                continue
            local = line.split()[3]  # State Recv-Q Send-Q Local Peer Process
            address, port = local.rsplit(':', 1)
            found.append((proto, address.strip('[]').split('%')[0], int(port)))
    return found


def shared_memory_ports(pid: int) -> set[str]:
    """Fast DDS shared-memory *port* files mapped in ``pid``: channels it delivers through.

    A participant maps its own segment as soon as the SHM transport exists; a port file
    (``fastrtps_port<N>``) only when shared memory is announced and used for user data.
    """
    maps = Path(f'/proc/{pid}/maps').read_text()
    return set(re.findall(r'/dev/shm/fastrtps_port\d+', maps))
