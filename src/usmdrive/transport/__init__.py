"""The pty transport: file descriptors, reconnects and links; never command semantics.

:class:`PtyPort` is the pseudo-terminal a host opens as its serial port;
:class:`PtyServer` moves bytes between it and a handler (``feed(bytes) -> bytes``)
while giving the engine time slices; :func:`serve_pty` is the whole serve loop with
signal handling; :class:`BackgroundServer` runs a server on a thread for tests.
"""

from usmdrive.transport.background import BackgroundServer
from usmdrive.transport.errors import LinkExistsError, TransportError
from usmdrive.transport.fds import open_fds
from usmdrive.transport.outbuf import OutputQueue
from usmdrive.transport.pacing import BITS_PER_BYTE_8N1, NOMINAL_BAUD, LinePacer
from usmdrive.transport.presence import HostPresence
from usmdrive.transport.pty_port import PtyPort, raw_8n1_attributes
from usmdrive.transport.pty_server import Handler, PtyServer, ServerStats, Tick
from usmdrive.transport.session import serve_pty
from usmdrive.transport.signals import install_signal_handlers

__all__ = [
    "BITS_PER_BYTE_8N1",
    "NOMINAL_BAUD",
    "BackgroundServer",
    "Handler",
    "HostPresence",
    "LinePacer",
    "LinkExistsError",
    "OutputQueue",
    "PtyPort",
    "PtyServer",
    "ServerStats",
    "Tick",
    "TransportError",
    "install_signal_handlers",
    "open_fds",
    "raw_8n1_attributes",
    "serve_pty",
]
