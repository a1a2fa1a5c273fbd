"""Who may use the service: anyone on loopback, a bearer token everywhere else.

A GPU host reachable on a network without a token would let anyone there queue GPU jobs, so
``check_bind`` refuses to listen beyond loopback without one (exit 2), and every request then needs
``Authorization: Bearer <token>`` (compared in constant time).
"""

from __future__ import annotations

import hmac
import ipaddress
import os
from pathlib import Path

from embody.serve.limits import ServeError, Unauthorized

LOOPBACK_NAMES = {"localhost", "ip6-localhost"}


def is_loopback(host: str) -> bool:
    if host in LOOPBACK_NAMES:
        return True
    try:
        return ipaddress.ip_address(host.strip("[]")).is_loopback
    except ValueError:
        return False  # a host name or a wildcard: treat as reachable from elsewhere


def read_token_file(path: str | os.PathLike) -> str:
    p = Path(path)
    if not p.is_file():
        raise ServeError(f"{p}: --token-file not found")
    try:
        token = p.read_text(encoding="utf-8").strip()
    except (OSError, UnicodeDecodeError) as exc:
        raise ServeError(f"{p}: cannot read the token ({exc})") from None
    if len(token) < 16 or any(c.isspace() for c in token):
        raise ServeError(f"{p}: the token must be one line of at least 16 characters without spaces")
    return token


def check_bind(host: str, token: str | None) -> None:
    if token is None and not is_loopback(host):
        raise ServeError(
            f"--host {host} listens beyond loopback: a bearer token is required (--token-file F); "
            "use --host 127.0.0.1 for local use"
        )


def check_request(authorization: str | None, token: str | None) -> None:
    """Raise ``Unauthorized`` unless the header carries the token (no token set: anyone may ask)."""
    if token is None:
        return
    if not authorization:
        raise Unauthorized("missing 'Authorization: Bearer <token>' header (this server requires a token)")
    scheme, _, given = authorization.partition(" ")
    if scheme.lower() != "bearer" or not given:
        raise Unauthorized("the Authorization header must be 'Bearer <token>'")
    if not hmac.compare_digest(given.strip().encode(), token.encode()):
        raise Unauthorized("wrong bearer token")
