"""Access token for a console served beyond loopback (as Jupyter does it).

Bound to a loopback address the console needs nothing: only this machine can reach it. Bound
to any other address (`--host 0.0.0.0`), every HTTP request and the websocket need the
token: the first page load carries it as `?token=...` and gets it back as an HttpOnly
cookie, which the page's assets and its websocket then send. A request without it, or with a
wrong one, gets "403 Forbidden" and one line saying a token is needed, nothing else: no
page, no scene, no controls. Tokens are compared in constant time.

viser has no hook for this, so `serve_with_token` wraps the `process_request` that viser
hands to `websockets.asyncio.server.serve` while the server starts (viser's
`ViserServer.__init__` binds the port before it returns). If that wrapping did not happen
(another viser version), it raises rather than serving without the token.
"""

from __future__ import annotations

import contextlib
import hmac
import http
import secrets
import threading
from collections.abc import Callable, Iterator
from urllib.parse import parse_qs, urlsplit

import websockets.asyncio.server
from websockets.datastructures import Headers
from websockets.http11 import Request, Response

LOOPBACK_HOSTS = ("127.0.0.1", "localhost", "::1")
COOKIE = "handover_console_token"
REFUSED_TEXT = "This console needs its access token: open the URL it printed when it started (…/?token=…).\n"
_patch_lock = threading.Lock()


def is_loopback(host: str) -> bool:
    """True for addresses only this machine can reach (127.0.0.0/8, ::1, localhost)."""
    return host in LOOPBACK_HOSTS or host.startswith("127.")


def new_token() -> str:
    """A fresh random token (32 hex digits: 128 bits)."""
    return secrets.token_hex(16)


def check_token(token: str) -> str:
    """`token` if usable in a URL and long enough to guess (ValueError naming what is wrong)."""
    if len(token) < 8 or not all(c.isalnum() or c in "-_." for c in token):
        raise ValueError(f"--token: expected at least 8 letters, digits, '-', '_' or '.', got {len(token)} characters")
    return token


def _request_token(request: Request) -> str | None:
    """The token a request carries: its `?token=` query, else its cookie."""
    query = parse_qs(urlsplit(request.path).query)
    if "token" in query:
        return query["token"][0]
    for header in request.headers.get_all("Cookie"):
        for part in header.split(";"):
            name, _, value = part.strip().partition("=")
            if name == COOKIE:
                return value
    return None


def token_gate(
    token: str, inner: Callable[[object, Request], Response | None] | None
) -> Callable[[object, Request], Response | None]:
    """A websockets `process_request` that refuses requests without `token`, else calls `inner`."""

    def process_request(connection: object, request: Request) -> Response | None:
        given = _request_token(request)
        if given is None or not hmac.compare_digest(given.encode(), token.encode()):
            body = REFUSED_TEXT.encode()
            headers = Headers(
                {"Content-Type": "text/plain; charset=utf-8", "Content-Length": str(len(body)), "Cache-Control": "no-store"}
            )
            return Response(http.HTTPStatus.FORBIDDEN, "Forbidden", headers, body)
        response = inner(connection, request) if inner is not None else None
        if response is not None and "token=" in request.path:
            response.headers["Set-Cookie"] = f"{COOKIE}={token}; HttpOnly; SameSite=Strict; Path=/"
        return response

    return process_request


@contextlib.contextmanager
def serve_with_token(token: str | None) -> Iterator[list[bool]]:
    """While open, websocket servers started in this process require `token` (None: no change).

    Yields a one-element list that is True once a server was wrapped: the caller checks it.
    """
    wrapped = [False]
    if token is None:
        yield wrapped
        return
    original = websockets.asyncio.server.serve

    class _Serve(original):  # type: ignore[misc, valid-type]  # the base is websockets' serve class as found at run time
        def __init__(
            self, *args: object, process_request: Callable[[object, Request], Response | None] | None = None, **kwargs: object
        ) -> None:
            wrapped[0] = True
            super().__init__(*args, process_request=token_gate(token, process_request), **kwargs)

    with _patch_lock:
        websockets.asyncio.server.serve = _Serve  # type: ignore[misc, assignment]  # patched while the token applies
        try:
            yield wrapped
        finally:
            websockets.asyncio.server.serve = original  # type: ignore[misc]  # restoring the class patched above


def access_urls(host: str, port: int, token: str | None) -> list[str]:
    """The URLs to print at start: with the token when there is one; for 0.0.0.0 / :: this machine's name and loopback."""
    query = f"/?token={token}" if token else "/"
    if host in ("0.0.0.0", "::", ""):
        import socket

        return [f"http://{socket.gethostname()}:{port}{query}", f"http://127.0.0.1:{port}{query}"]
    shown = f"[{host}]" if ":" in host else host
    return [f"http://{shown}:{port}{query}"]


__all__ = [
    "COOKIE",
    "LOOPBACK_HOSTS",
    "REFUSED_TEXT",
    "access_urls",
    "check_token",
    "is_loopback",
    "new_token",
    "serve_with_token",
    "token_gate",
]
