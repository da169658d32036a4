"""A pseudo-terminal that behaves as the drive controller's RS232 port."""

from __future__ import annotations

import os
import stat
import termios
from pathlib import Path
from types import TracebackType

from usmdrive.transport.errors import LinkExistsError, TransportError
from usmdrive.transport.pacing import NOMINAL_BAUD

#: termios speed constants by line rate, bit/s
_SPEEDS: dict[int, int] = {
    9600: termios.B9600,
    19200: termios.B19200,
    38400: termios.B38400,
    57600: termios.B57600,
    115200: termios.B115200,
    230400: termios.B230400,
}

# termios list indices (see termios.tcgetattr)
_IFLAG, _OFLAG, _CFLAG, _LFLAG, _ISPEED, _OSPEED, _CC = range(7)


def raw_8n1_attributes(attributes: list, baudrate: int) -> list:
    """Terminal attributes for a raw 8N1 line without flow control or echo.

    Parameters
    ----------
    attributes : list
        Attributes as returned by ``termios.tcgetattr``.
    baudrate : int
        Nominal line rate, bit/s (one of the standard rates).

    Returns
    -------
    list
        A new attribute list for ``termios.tcsetattr``: no input or output
        processing (CR, LF and control bytes pass unchanged), 8 data bits, no
        parity, one stop bit, no XON/XOFF and no RTS/CTS, no echo, non-canonical
        with reads returning as soon as one byte is there.
    """
    try:
        speed = _SPEEDS[baudrate]
    except KeyError as exc:
        raise TransportError(f"unsupported baud rate {baudrate}; one of {sorted(_SPEEDS)}") from exc
    attrs = [*attributes[:_CC], list(attributes[_CC])]
    attrs[_IFLAG] &= ~(
        termios.IGNBRK
        | termios.BRKINT
        | termios.PARMRK
        | termios.ISTRIP
        | termios.INLCR
        | termios.IGNCR
        | termios.ICRNL
        | termios.IXON
        | termios.IXOFF
        | termios.IXANY
        | termios.INPCK
    )
    attrs[_OFLAG] &= ~termios.OPOST
    attrs[_CFLAG] &= ~(
        termios.CSIZE | termios.PARENB | termios.CSTOPB | getattr(termios, "CRTSCTS", 0)
    )
    attrs[_CFLAG] |= termios.CS8 | termios.CREAD | termios.CLOCAL
    attrs[_LFLAG] &= ~(
        termios.ECHO
        | termios.ECHOE
        | termios.ECHOK
        | termios.ECHONL
        | termios.ICANON
        | termios.ISIG
        | termios.IEXTEN
    )
    attrs[_ISPEED] = speed
    attrs[_OSPEED] = speed
    attrs[_CC][termios.VMIN] = 1
    attrs[_CC][termios.VTIME] = 0
    return attrs


class PtyPort:
    """A pty pair whose slave is the port a host opens.

    The port opens with its own descriptor of the slave held: while it is held, a
    host closing the port is never the last close, so the master never sees EIO or a
    hang-up. :meth:`release_slave` closes it (a :class:`PtyServer` does so to notice
    hosts leaving); the line settings stay on the pty either way, so a host
    reopening the port finds the raw 8N1 settings, or the ones it left.

    Parameters
    ----------
    link : str or Path, optional
        Create a symlink at this path pointing at the slave. Refused if anything
        exists there already (file, directory, symlink, dangling symlink). Removed on
        :meth:`close` only if it is still the very link this port created.
    mode : int
        Permission bits of the slave device; owner read/write only by default.
    baudrate : int
        Nominal line rate, bit/s, set on the slave (a pty does not pace it).

    Attributes
    ----------
    path : str
        The slave device path (``/dev/pts/N``) a host opens.
    link : Path or None
        The stable link, if one was requested.
    """

    def __init__(
        self,
        *,
        link: str | os.PathLike[str] | None = None,
        mode: int = 0o600,
        baudrate: int = NOMINAL_BAUD,
    ) -> None:
        self.link = None if link is None else Path(link)
        if self.link is not None and os.path.lexists(self.link):
            raise LinkExistsError(f"link path {self.link} already exists; not replacing it")
        self._link_identity: tuple[int, int] | None = None
        self._link_fd = -1
        try:
            self._master, self._slave = os.openpty()
        except OSError as exc:
            raise TransportError(f"cannot open a pseudo-terminal: {exc}") from exc
        self._closed = False
        self._slave_held = True
        try:
            os.set_blocking(self._master, False)
            attrs = raw_8n1_attributes(termios.tcgetattr(self._slave), baudrate)
            termios.tcsetattr(self._slave, termios.TCSANOW, attrs)
            os.fchmod(self._slave, mode)
            self.path = os.ttyname(self._slave)
            if self.link is not None:
                self._make_link()
        except BaseException:
            self.close()
            raise

    def _make_link(self) -> None:
        assert self.link is not None
        try:
            # symlink() never follows or replaces: it fails if the name exists at all.
            os.symlink(self.path, self.link)
        except FileExistsError as exc:
            raise LinkExistsError(
                f"link path {self.link} already exists; not replacing it"
            ) from exc
        except OSError as exc:
            raise TransportError(f"cannot create link {self.link}: {exc}") from exc
        # Pin the link's inode with an O_PATH descriptor: while it is held, no file made
        # later can get the same inode number (tmpfs reuses freed numbers at once), so
        # the identity check at cleanup cannot be fooled by a look-alike.
        try:
            self._link_fd = os.open(self.link, os.O_PATH | os.O_NOFOLLOW | os.O_CLOEXEC)
        except OSError as exc:
            raise TransportError(f"cannot hold link {self.link}: {exc}") from exc
        pinned = os.fstat(self._link_fd)
        self._link_identity = (pinned.st_dev, pinned.st_ino)
        if not stat.S_ISLNK(pinned.st_mode):
            raise LinkExistsError(f"link path {self.link} was replaced while it was made")

    def _remove_link(self) -> None:
        if self.link is None or self._link_identity is None:
            return
        identity, self._link_identity = self._link_identity, None
        try:
            info = os.lstat(self.link)
            if not stat.S_ISLNK(info.st_mode) or (info.st_dev, info.st_ino) != identity:
                return
            if os.readlink(self.link) != self.path:
                return
            os.unlink(self.link)
        except FileNotFoundError:
            return
        except OSError as exc:
            raise TransportError(f"cannot remove link {self.link}: {exc}") from exc
        finally:
            self._release_link_fd()

    def _release_link_fd(self) -> None:
        if self._link_fd >= 0:
            os.close(self._link_fd)
            self._link_fd = -1

    @property
    def master_fd(self) -> int:
        """The master descriptor the server reads and writes (non-blocking)."""
        if self._closed:
            raise TransportError("port is closed")
        return self._master

    @property
    def slave_fd(self) -> int:
        """The port's own slave descriptor (held open; never read by the port).

        Raises
        ------
        TransportError
            If the port is closed or the descriptor was released.
        """
        if self._closed:
            raise TransportError("port is closed")
        if not self._slave_held:
            raise TransportError("the port's slave descriptor was released")
        return self._slave

    @property
    def holds_slave(self) -> bool:
        """True while the port keeps its own slave descriptor open."""
        return self._slave_held and not self._closed

    def release_slave(self) -> None:
        """Close the port's own slave descriptor, so the last host's close is seen.

        From then on, whenever no host has the slave open, the master polls
        ``POLLHUP`` and reads fail with ``EIO`` (after any bytes still buffered).
        Idempotent.
        """
        if self._closed:
            raise TransportError("port is closed")
        if self._slave_held:
            self._slave_held = False
            os.close(self._slave)

    @property
    def closed(self) -> bool:
        """True once :meth:`close` has run."""
        return self._closed

    def fileno(self) -> int:
        """The master descriptor, so the port can be given to ``selectors``."""
        return self.master_fd

    def discard_to_host(self) -> None:
        """Drop bytes already delivered to the slave that no host has read yet.

        With the slave released, the slave is opened for the flush and closed again
        (not as a controlling terminal); that close is then the last one, so the
        master sees a hang-up, as it does while no host has the port open.
        """
        if self._closed:
            raise TransportError("port is closed")
        if self._slave_held:
            self._flush(self._slave)
            return
        try:
            fd = os.open(self.path, os.O_RDWR | os.O_NOCTTY | os.O_NONBLOCK)
        except OSError as exc:
            raise TransportError(f"cannot open {self.path} to flush it: {exc}") from exc
        try:
            self._flush(fd)
        finally:
            os.close(fd)

    def _flush(self, slave: int) -> None:
        try:
            termios.tcflush(slave, termios.TCIFLUSH)
        except termios.error as exc:
            raise TransportError(f"cannot flush {self.path}: {exc}") from exc

    def close(self) -> None:
        """Remove the link (if still ours) and close both descriptors; idempotent."""
        if self._closed:
            return
        self._closed = True
        try:
            self._remove_link()
        finally:
            self._release_link_fd()
            slave = getattr(self, "_slave", -1) if getattr(self, "_slave_held", True) else -1
            for fd in (getattr(self, "_master", -1), slave):
                if fd >= 0:
                    os.close(fd)

    def __enter__(self) -> PtyPort:
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        self.close()

    def __repr__(self) -> str:
        state = "closed" if self._closed else "open"
        return f"PtyPort(path={getattr(self, 'path', None)!r}, link={self.link!s}, {state})"
