"""Find processes by the ROS_DOMAIN_ID in their environment (to prove no orphan survives)."""

from __future__ import annotations

from pathlib import Path

__all__ = ['processes_on_domain']


def processes_on_domain(domain: int) -> list[tuple[int, str]]:
    """(pid, command line) of every live process whose environment has ROS_DOMAIN_ID=domain."""
    needle = f'ROS_DOMAIN_ID={domain}'.encode()
    found = []
    for proc in Path('/proc').iterdir():
        if not proc.name.isdigit():
            continue
        try:
            environ = (proc / 'environ').read_bytes().split(b'\0')
            if needle not in environ:
                continue
            status = (proc / 'status').read_text()
            if '\nState:\tZ' in status:
                continue  # a zombie is already dead; its parent reaps it
            cmdline = (proc / 'cmdline').read_bytes().replace(b'\0', b' ').decode(errors='replace')
        except (OSError, PermissionError):
            continue
        found.append((int(proc.name), cmdline.strip()))
    return found
