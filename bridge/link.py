"""A UDP endpoint that talks to one peer, and the counters of what it received and dropped.

Standard-library sockets only. The socket is not ``connect``-ed, so that a datagram from another sender is
seen, counted (``LinkCounters.foreign``) and dropped rather than silently filtered by the kernel. Every
receive goes into one pre-allocated buffer (:attr:`Endpoint.buffer`; the receive returns the datagram's size
and the caller decodes it in place) and waits with ``select.select`` for at most the time it is given; a
datagram that is already there costs one ``recvfrom_into`` and no clock reading.
"""

from __future__ import annotations

import errno
import select
import socket
import time
from dataclasses import asdict, dataclass
from typing import Any

from pam_axis.bridge.protocol import MAX_DATAGRAM
from pam_axis.errors import InputError

__all__ = ["Endpoint", "LinkCounters", "LinkError", "parse_address"]

Address = tuple[str, int]


class LinkError(InputError):
    """An address that cannot be resolved or bound (a port in use, a host that does not exist)."""


@dataclass
class LinkCounters:
    """What one end of the link sent, received and dropped (counts).

    Attributes
    ----------
    sent : int
        Datagrams sent (resends included).
    received : int
        Valid datagrams from the peer.
    malformed : int
        Datagrams of the wrong size, magic, version or kind, with a non-finite number, unknown status bits
        or values out of range: dropped.
    foreign : int
        Datagrams from a sender other than the peer: dropped.
    duplicated : int
        Valid datagrams that repeat one already handled: dropped (a controller answers a repeated readings
        datagram with the command it sent for it).
    out_of_order : int
        Valid datagrams older than one already handled: dropped.
    lost : int
        Sequence numbers never received (gaps in what arrived).
    late : int
        Commands that arrived after the period they were computed for (realtime pace).
    resent : int
        Datagrams sent again because no answer came (lockstep pace, the hello, the last readings).
    """

    sent: int = 0
    received: int = 0
    malformed: int = 0
    foreign: int = 0
    duplicated: int = 0
    out_of_order: int = 0
    lost: int = 0
    late: int = 0
    resent: int = 0

    def as_dict(self) -> dict[str, int]:
        """Return the counters as a plain dict (for ``metrics.json``)."""
        return asdict(self)


def parse_address(text: str, flag: str) -> Address:
    """Resolve ``HOST:PORT`` (``[v6]:PORT`` for IPv6) to a socket address.

    Parameters
    ----------
    text : str
        The address as the user wrote it.
    flag : str
        The option it came from, for the message.

    Raises
    ------
    LinkError
        No port, a port outside 0..65535, a host that does not resolve.
    """
    shown = text if len(text) <= 80 else text[:77] + "..."
    host, sep, port_text = text.rpartition(":")
    if not sep or not host or not port_text.isdigit():
        raise LinkError(f"{flag} {shown!r}: expected HOST:PORT, e.g. 127.0.0.1:5005")
    port = int(port_text)
    if port > 65535:
        raise LinkError(f"{flag} {shown!r}: port {port} is outside 0..65535")
    if host.startswith("[") and host.endswith("]"):
        host = host[1:-1]
    try:
        infos = socket.getaddrinfo(host, port, type=socket.SOCK_DGRAM, proto=socket.IPPROTO_UDP)
    except (socket.gaierror, UnicodeError, ValueError) as exc:
        raise LinkError(f"{flag} {shown!r}: cannot resolve host {host!r} ({exc})") from None
    family, _, _, _, sockaddr = infos[0]
    return (str(sockaddr[0]), int(sockaddr[1])) if family == socket.AF_INET else (str(sockaddr[0]), port)


def _family(address: Address) -> socket.AddressFamily:
    return socket.AF_INET6 if ":" in address[0] else socket.AF_INET


class Endpoint:
    """One UDP socket, bound to a local address, that exchanges datagrams with one peer.

    Parameters
    ----------
    local : tuple[str, int]
        Address to bind (port 0: a free port).
    peer : tuple[str, int], optional
        The only sender whose datagrams are accepted; ``None`` until :meth:`set_peer`.
    flag : str
        The option the local address came from, for messages.
    """

    def __init__(self, local: Address, peer: Address | None = None, flag: str = "--listen") -> None:
        self.counters = LinkCounters()
        self.peer = peer
        #: The receive buffer: after :meth:`receive` returned ``n >= 0`` the datagram is its first n bytes.
        self.buffer = bytearray(MAX_DATAGRAM + 1)  # one byte more: an oversized datagram shows as such
        #: The sender of the last datagram received (normalised to (host, port)) while no peer was set.
        self.sender: Address | None = None
        sock = socket.socket(_family(local), socket.SOCK_DGRAM)
        try:
            sock.bind(local)
        except OSError as exc:
            sock.close()
            why = "the port is in use" if exc.errno == errno.EADDRINUSE else exc.strerror or str(exc)
            raise LinkError(f"{flag} {local[0]}:{local[1]}: cannot bind: {why}") from None
        sock.setblocking(False)
        self._sock: Any = None
        self.attach(sock)

    def attach(self, sock: Any) -> None:
        """Exchange the datagrams through ``sock`` from now on (a socket attached before is closed).

        ``sock`` is anything with a non-blocking socket's ``recvfrom_into``, ``sendto``, ``fileno`` and
        ``close``: the bound UDP socket, or the replay of a recorded run (``benchmarks/bridge_cycle.py``).
        """
        if self._sock is not None:
            self._sock.close()
        self._sock = sock
        self._recv_into = sock.recvfrom_into
        self._sendto = sock.sendto
        self._wait = (sock,)

    @property
    def address(self) -> Address:
        """The bound local address (the real port when 0 was asked for)."""
        host, port = self._sock.getsockname()[:2]
        return str(host), int(port)

    def set_peer(self, peer: Address) -> None:
        """Accept datagrams from ``peer`` only, and send to it."""
        self.peer = peer

    def send(self, data: bytes | bytearray) -> None:
        """Send a datagram to the peer (a full socket buffer or an unreachable peer drops it, as UDP does)."""
        peer = self.peer
        if peer is None:
            raise RuntimeError("Endpoint.send before the peer is known")
        try:
            self._sendto(data, peer)
        except (BlockingIOError, ConnectionRefusedError, InterruptedError):
            return
        self.counters.sent += 1

    def receive(self, timeout_s: float) -> int:
        """Wait at most ``timeout_s`` for one datagram from the peer; returns its size, or -1 if none came.

        The datagram is the first ``size`` bytes of :attr:`buffer`, valid until the next call. A datagram
        from another sender than the peer (once it is known) is counted as foreign and the wait goes on;
        while no peer is set, :attr:`sender` tells who sent it.
        """
        recv_into, buffer = self._recv_into, self.buffer
        deadline = -1.0
        while True:
            try:
                n, sender = recv_into(buffer)
            except (BlockingIOError, InterruptedError):
                now = time.perf_counter()
                if deadline < 0.0:
                    deadline = now + max(timeout_s, 0.0)
                left = deadline - now
                if left <= 0.0:
                    return -1
                select.select(self._wait, (), (), left)  # microsecond resolution (poll's is a millisecond)
                continue
            except ConnectionRefusedError:  # an ICMP port-unreachable from an earlier send: not a datagram
                continue
            if sender == self.peer or self._accept(sender):
                return n

    def _accept(self, sender: Any) -> bool:
        """Tell whether a sender that is not literally the peer is accepted (as the peer, or none is set)."""
        address = (str(sender[0]), int(sender[1]))
        if self.peer is None:
            self.sender = address
            return True
        if address == self.peer:  # the same peer, written otherwise (an IPv6 address with flow and scope)
            return True
        self.counters.foreign += 1
        return False

    def close(self) -> None:
        """Close the socket."""
        self._sock.close()

    def __enter__(self) -> Endpoint:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
