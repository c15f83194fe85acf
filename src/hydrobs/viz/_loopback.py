"""Which addresses the viewer server may listen on, and which requests it answers.

Pure functions (no tornado, no meshcat), shared by the server process
(:mod:`hydrobs.viz._meshcat_server`) and its parent (:mod:`hydrobs.viz.server`).
"""

from __future__ import annotations

import ipaddress
from urllib.parse import urlsplit

LOOPBACK = "127.0.0.1"


def loopback_host(host: str) -> str:
    """The address to bind for ``host``: a loopback IP address as given, ``localhost`` as
    127.0.0.1; ValueError for anything else (with the reason and the fix)."""
    h = str(host).strip()
    if h.lower() == "localhost":
        return LOOPBACK
    try:
        ip = ipaddress.ip_address(h.strip("[]"))
    except ValueError:
        raise ValueError(f"host = {host!r} is not an IP address or 'localhost'; the viewer "
                         f"serves on loopback only, e.g. host='{LOOPBACK}'") from None
    if not ip.is_loopback:
        raise ValueError(f"host = {host!r} is not a loopback address; the viewer has no "
                         f"authentication and serves on loopback only (127.0.0.1, ::1). To "
                         "view it from another machine, forward the port: ssh -L "
                         "PORT:127.0.0.1:PORT this-machine")
    return str(ip)


def url_host(address: str) -> str:
    """``address`` as written in a URL (IPv6 in brackets)."""
    return f"[{address}]" if ":" in address else address


def _names(address: str) -> set[str]:
    """The host names a request to a server bound to ``address`` may use."""
    names = {url_host(address).lower()}
    if address == LOOPBACK:
        names.add("localhost")
    return names


def _host_port(netloc: str) -> tuple[str, int | None] | None:
    """(lower-case host, port or None) of ``host[:port]``; None if malformed."""
    try:
        parts = urlsplit("//" + netloc)
        port = parts.port
        host = parts.hostname
    except ValueError:
        return None
    if not host or parts.username is not None or parts.password is not None or parts.path:
        return None
    return (url_host(host).lower(), port)


def refusal(headers, address: str, port: int) -> str | None:
    """Why a request with these headers is refused by a server bound to ``address``:``port``,
    or None if it is accepted.

    Accepted: ``Host`` names the server (``127.0.0.1:port`` or ``localhost:port`` for
    127.0.0.1, ``[::1]:port`` for ::1, and so on; the port may be omitted only when it is 80),
    and ``Origin``, when present, is ``http://`` + such a host. Everything else is refused,
    ``Origin: null`` (sandboxed or ``file://`` pages) included."""
    names = _names(address)
    host = headers.get("Host")
    if not host:
        return "no Host header"
    hp = _host_port(host.strip())
    if hp is None or hp[0] not in names or (hp[1] if hp[1] is not None else 80) != port:
        return f"Host {host!r} is not this server ({url_host(address)}:{port})"
    origin = headers.get("Origin")
    if origin is not None:
        try:
            o = urlsplit(origin.strip())
        except ValueError:
            o = None
        ohp = _host_port(o.netloc) if o is not None and o.scheme == "http" \
            and o.path in ("", "/") and not o.query else None
        if ohp is None or ohp[0] not in names or (ohp[1] if ohp[1] is not None else 80) != port:
            return f"Origin {origin!r} is not a page of this server"
    return None
