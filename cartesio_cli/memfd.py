"""Anonymous shared memory (``memfd_create``): nothing is ever named in ``/dev/shm``.

A segment is shared by handing its file descriptor to another process (``pass_fds`` for a
child, ``SCM_RIGHTS`` over a Unix socket otherwise); the kernel frees it when the last
process holding it ends, whatever the way it ends.
"""

from __future__ import annotations

import contextlib
import mmap
import os


class Segment:
    """A shared-memory file mapped into this process (created here, or received as an fd)."""

    def __init__(self, fd: int, size: int) -> None:
        self.fd = fd
        self.size = size
        self.map = mmap.mmap(fd, size)

    @classmethod
    def create(cls, size: int, name: str = "cartesio") -> Segment:
        """A new anonymous segment of ``size`` bytes (zeroed)."""
        fd = os.memfd_create(name, os.MFD_CLOEXEC)
        os.ftruncate(fd, size)
        return cls(fd, size)

    @classmethod
    def from_fd(cls, fd: int) -> Segment:
        """Map a segment received from another process (this process now owns ``fd``)."""
        return cls(fd, os.fstat(fd).st_size)

    def close(self) -> None:
        """Unmap and close (views into the map must be dropped first)."""
        with contextlib.suppress(BufferError):  # a NumPy view is alive: the map goes with it
            self.map.close()
        if self.fd >= 0:
            os.close(self.fd)
            self.fd = -1
