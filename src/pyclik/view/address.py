"""The address the browser view serves on, checked before anything starts.

viser binds its port in a thread of its own and waits for that thread without a timeout:
a port out of range or a host that is not this computer's ends the thread and leaves the
caller waiting for ever (and a taken port is silently swapped for the next free one).
:func:`check_address` binds the address as viser's server will (every address the host
names, ``SO_REUSEADDR`` as asyncio sets it), and lets go at once, so that what cannot be
served is one error, before any run is computed or any server started.
"""

from __future__ import annotations

import socket

from pyclik.errors import InvalidInputError

PORTS = range(0, 65536)
"""TCP ports the view may serve on; 0 lets the system pick a free one."""


def check_address(host: str, port: int) -> None:
    """Refuse an address the view could not serve on.

    Args:
        host: Name or address to serve on (``""``: every interface).
        port: TCP port; 0 for any free one.

    Raises:
        InvalidInputError: The port is outside 0-65535, or ``host:port`` cannot be bound
            (a host of another computer, a port in use); the message names both.
    """
    if isinstance(port, bool) or not isinstance(port, int) or port not in PORTS:
        raise InvalidInputError(f"view: port: expected an integer in 0-65535, got {port!r}")
    where = f"{host}:{port}"
    try:
        # Names are resolved by the system (a numeric address never leaves this computer).
        addresses = socket.getaddrinfo(
            host or None, port, type=socket.SOCK_STREAM, flags=socket.AI_PASSIVE
        )
    except (socket.gaierror, UnicodeError) as exc:
        raise InvalidInputError(f"view: cannot serve on {where}: unknown host ({exc})") from exc
    for family, kind, protocol, _, address in addresses:
        with socket.socket(family, kind, protocol) as probe:
            probe.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
            if family == socket.AF_INET6:
                probe.setsockopt(socket.IPPROTO_IPV6, socket.IPV6_V6ONLY, 1)
            try:
                probe.bind(address)
            except OSError as exc:
                raise InvalidInputError(
                    f"view: cannot serve on {where} ({exc.strerror or exc})"
                ) from exc
