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
import stat
import sys

from usmdrive.transport.pty_port import PtyPort

#: the reply to every line
REPLY = b"0\n"


def serve() -> None:
    """Answer lines until killed, or until stdin closes when it is a pipe."""
    port = PtyPort()  # holds its own slave descriptor: no hang-up between hosts
    print(port.path, flush=True)
    loop = select.epoll()
    loop.register(port.master_fd, select.EPOLLIN)
    stdin = sys.stdin.fileno()
    if stat.S_ISFIFO(os.fstat(stdin).st_mode):  # a pipe from the bench: its end is ours
        loop.register(stdin, select.EPOLLIN | select.EPOLLHUP)
    while True:
        for fd, _ in loop.poll():
            if fd == stdin:
                if not os.read(stdin, 4096):
                    return  # closed
                continue
            try:
                data = os.read(port.master_fd, 4096)
            except BlockingIOError:
                continue
            lines = data.count(b"\n")
            if lines:
                os.write(port.master_fd, REPLY * lines)


if __name__ == "__main__":
    serve()
