"""A raw pseudo-terminal pair for the device emulators, optionally reachable through a symlink."""

from __future__ import annotations

import os
import tty
from typing import Optional


class PtyPair:
    """
    The master (emulator) and slave (host driver) ends of a pseudo-terminal, in raw mode.

    ``link``, when given, is a symlink to the slave device (like a udev name), replaced
    atomically on open and removed on close if it still points at this pty.
    """

    def __init__(self, link: Optional[str] = None) -> None:
        self.link = link
        self.master: Optional[int] = None
        self.slave: Optional[int] = None
        self.slave_name: Optional[str] = None

    def open(self) -> str:  # noqa: A003 - the natural name, as for files
        """Create the pty (non-blocking master) and the symlink; return the slave device path."""
        master, slave = os.openpty()
        for fd in (master, slave):
            try:
                tty.setraw(fd)
            except Exception:  # noqa: B902 - best effort: the host sets raw mode too
                pass
        os.set_blocking(master, False)
        self.master, self.slave = master, slave
        self.slave_name = os.ttyname(slave)
        if self.link:
            tmp = f'{self.link}.tmp{os.getpid()}'
            try:
                os.unlink(tmp)
            except FileNotFoundError:
                pass
            os.symlink(self.slave_name, tmp)
            os.replace(tmp, self.link)
        return self.slave_name

    @property
    def is_open(self) -> bool:
        """Return whether the pty is open (the device is 'plugged in')."""
        return self.master is not None

    def close(self) -> None:
        """Close both ends (the host sees the device vanish) and remove our symlink."""
        if self.link and self.master is not None:
            try:
                if os.path.islink(self.link) and os.readlink(self.link) == self.slave_name:
                    os.unlink(self.link)
            except OSError:
                pass
        for fd in (self.master, self.slave):
            if fd is not None:
                try:
                    os.close(fd)
                except OSError:
                    pass
        self.master = self.slave = None
