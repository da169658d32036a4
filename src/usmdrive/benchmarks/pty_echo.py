"""The machine's floor for a round trip: a server that answers every line at once.

Run as ``python -m usmdrive.benchmarks.pty_echo``: it opens a pty (raw, 8N1 as the
emulator's), prints the slave's path on stdout and answers each line it receives with
``0`` and LF, from one epoll loop with ``os.read`` and ``os.write``: what any Python
server on a pty pays for the kernel's wake-ups and two system calls, with no framing,
parsing or model behind it. The latency benchmark measures it with the same client
and the same queries as the emulator, in the same run, so the two can be compared.
"""

from __future__ import annotations

import os
import select
import sys

from usmdrive.transport.pty_port import PtyPort

#: the reply to every line
REPLY = b"0\n"


def serve() -> None:
    """Answer lines until killed (stdin closing also ends it)."""
    port = PtyPort()  # holds its own slave descriptor: no hang-up between hosts
    print(port.path, flush=True)
    loop = select.epoll()
    loop.register(port.master_fd, select.EPOLLIN)
    loop.register(sys.stdin.fileno(), select.EPOLLIN | select.EPOLLHUP)
    while True:
        for fd, _ in loop.poll():
            if fd != port.master_fd:
                return
            try:
                data = os.read(port.master_fd, 4096)
            except BlockingIOError:
                continue
            lines = data.count(b"\n")
            if lines:
                os.write(port.master_fd, REPLY * lines)


if __name__ == "__main__":
    serve()
