"""Channels between the control process and its clients: shared memory (:mod:`.shm`), the
handshake and message kinds (:mod:`.protocol`), and the client (:mod:`.remote`)."""
