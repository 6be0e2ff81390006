"""Anonymous shared memory (``memfd_create``): nothing is ever named in ``/dev/shm``.

A segment is shared by handing its file descriptor to another process (``pass_fds`` for a
child, ``SCM_RIGHTS`` over a Unix socket otherwise); the kernel frees it when the last
process holding it ends, whatever the way it ends. Its size is sealed: a process that was
handed a segment cannot shrink it under another's mapping (which would kill that process with
SIGBUS), and :meth:`Segment.from_fd` refuses a segment that is not sealed so.
"""

from __future__ import annotations

import contextlib
import fcntl
import mmap
import os

SIZE_SEALS = fcntl.F_SEAL_SHRINK | fcntl.F_SEAL_GROW | fcntl.F_SEAL_SEAL


class Segment:
    """A shared-memory file mapped into this process (created here, or received as an fd)."""

    def __init__(self, fd: int, size: int) -> None:
        self.fd = fd
        self.size = size
        self.map = mmap.mmap(fd, size)

    @classmethod
    def create(cls, size: int, name: str = "cartesio") -> Segment:
        """A new anonymous segment of ``size`` bytes (zeroed)."""
        fd = os.memfd_create(name, os.MFD_CLOEXEC | os.MFD_ALLOW_SEALING)
        os.ftruncate(fd, size)
        fcntl.fcntl(fd, fcntl.F_ADD_SEALS, SIZE_SEALS)
        return cls(fd, size)

    @classmethod
    def from_fd(cls, fd: int) -> Segment:
        """Map a segment received from another process (this process now owns ``fd``);
        ``ValueError`` (and ``fd`` closed) if it is not a memory file of sealed size."""
        try:
            seals = fcntl.fcntl(fd, fcntl.F_GET_SEALS)
        except OSError:
            seals = 0
        size = os.fstat(fd).st_size
        if seals & SIZE_SEALS != SIZE_SEALS or size <= 0:
            os.close(fd)
            raise ValueError("a shared segment must be a memfd of sealed, non-zero size")
        return cls(fd, size)

    def close(self) -> None:
        """Unmap and close (views into the map must be dropped first)."""
        with contextlib.suppress(BufferError):  # a NumPy view is alive: the map goes with it
            self.map.close()
        if self.fd >= 0:
            os.close(self.fd)
            self.fd = -1
