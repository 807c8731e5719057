"""Who may talk to the server: the token, the cookie, and the Host and Origin checks.

- **Token.** Every request carries the access token printed at start-up: as the
  ``token`` query parameter, an ``Authorization: Bearer`` header or the cookie. Opening
  the page with ``?token=…`` moves it into an ``HttpOnly``, ``SameSite=Strict`` cookie
  (named after the port, so two servers do not clobber each other's) and redirects to
  the same URL without it, so the token leaves the address bar and the history.
- **Host.** The ``Host`` header must name ``localhost``, an IP address or the host
  the server was bound to: a page on another domain that re-points its DNS name at
  127.0.0.1 (DNS rebinding) is refused.
- **Origin.** A browser request sent from another page (its ``Origin`` header is not
  this server's, or ``Sec-Fetch-Site`` says ``cross-site``/``same-site``) is refused, so
  a web page open in the same browser cannot drive the server; only following a link
  (a GET navigation, which cannot read the answer and carries no cookie) goes on to the
  token check. There are no CORS headers: no other origin may read the answers.
"""

from __future__ import annotations

import hmac
import html as html_text
import ipaddress
import json
import secrets
from collections.abc import Awaitable, Callable, Iterable, MutableMapping
from dataclasses import dataclass
from typing import Any
from urllib.parse import parse_qsl, urlencode

__all__ = ["Guard", "new_token"]

Scope = MutableMapping[str, Any]
Message = MutableMapping[str, Any]
Receive = Callable[[], Awaitable[Message]]
Send = Callable[[Message], Awaitable[None]]
ASGIApp = Callable[[Scope, Receive, Send], Awaitable[None]]

_LOCAL_NAMES = {"localhost", "localhost.localdomain"}


def new_token() -> str:
    return secrets.token_urlsafe(24)


def _host_name(host: str) -> str:
    """The name in a Host header, without port and brackets, lower case."""
    host = host.strip().lower()
    if host.startswith("["):
        return host[1:host.find("]")] if "]" in host else host[1:]
    return host.rsplit(":", 1)[0] if host.count(":") == 1 else host


def _is_ip(name: str) -> bool:
    try:
        ipaddress.ip_address(name)
    except ValueError:
        return False
    return True


@dataclass
class Guard:
    """ASGI middleware enforcing the token, Host and Origin rules on every request."""

    app: ASGIApp
    token: str
    port: int
    bound_host: str = "127.0.0.1"
    allowed_origins: Iterable[str] = ()

    @property
    def cookie_name(self) -> str:
        return f"curveflow_token_{self.port}"

    def _host_ok(self, host: str) -> bool:
        name = _host_name(host)
        return bool(name) and (name in _LOCAL_NAMES or _is_ip(name) or
                               name == _host_name(self.bound_host))

    def _origin_ok(self, method: str, headers: dict[str, str]) -> bool:
        origin = headers.get("origin")
        if origin is not None and origin not in self.allowed_origins and \
                origin.lower() != f"http://{headers.get('host', '').lower()}":
            return False
        site = headers.get("sec-fetch-site")
        # a link followed from another page (a GET navigation) cannot read the answer and
        # carries no cookie (SameSite=Strict): it is let through to the token check
        navigation = method == "GET" and headers.get("sec-fetch-mode") == "navigate"
        return site in (None, "same-origin", "none") or origin in self.allowed_origins \
            or navigation

    def _token_of(self, scope: Scope, headers: dict[str, str]) -> tuple[str | None, bool]:
        """The token presented, and whether it came in the query string."""
        query = dict(parse_qsl(scope.get("query_string", b"").decode("latin-1")))
        if "token" in query:
            return query["token"], True
        auth = headers.get("authorization", "")
        if auth.lower().startswith("bearer "):
            return auth[7:].strip(), False
        for part in headers.get("cookie", "").split(";"):
            name, _, value = part.strip().partition("=")
            if name == self.cookie_name:
                return value, False
        return None, False

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] == "websocket":  # none served
            await send({"type": "websocket.close", "code": 1008})
            return
        if scope["type"] != "http":
            await self.app(scope, receive, send)
            return
        headers = {k.decode("latin-1").lower(): v.decode("latin-1")
                   for k, v in scope.get("headers", [])}
        if not self._host_ok(headers.get("host", "")):
            await _refuse(send, 403, "bad_host", "this server answers only requests "
                          "addressed to localhost or an IP address (Host header "
                          f"{headers.get('host', '')!r} refused)")
            return
        if not self._origin_ok(scope.get("method", ""), headers):
            await _refuse(send, 403, "cross_origin", "requests from other web pages are "
                          "refused (Origin "
                          f"{headers.get('origin', headers.get('sec-fetch-site'))!r})")
            return
        token, in_query = self._token_of(scope, headers)
        if token is None or not hmac.compare_digest(token.encode(), self.token.encode()):
            await _refuse(send, 401, "unauthorized",
                          "missing or wrong access token: open the URL that "
                          "`curveflow serve` printed (…/?token=…), or send the token as "
                          "a `token` query parameter or an `Authorization: Bearer` header",
                          html=scope.get("path", "/") == "/" and
                          "text/html" in headers.get("accept", ""))
            return
        if in_query and scope.get("method") == "GET" and \
                not scope.get("path", "").startswith("/api/"):
            await self._move_to_cookie(scope, send)
            return
        await self.app(scope, receive, send)

    async def _move_to_cookie(self, scope: Scope, send: Send) -> None:
        query = [(k, v) for k, v in parse_qsl(scope.get("query_string", b"").decode())
                 if k != "token"]
        location = scope.get("path", "/") + (f"?{urlencode(query)}" if query else "")
        cookie = (f"{self.cookie_name}={self.token}; HttpOnly; SameSite=Strict; Path=/")
        await send({"type": "http.response.start", "status": 303,
                    "headers": [(b"location", location.encode()),
                                (b"set-cookie", cookie.encode()),
                                (b"cache-control", b"no-store"),
                                (b"content-length", b"0")]})
        await send({"type": "http.response.body", "body": b""})


async def _refuse(send: Send, status: int, code: str, message: str, html: bool = False) -> None:
    if html:
        body = (f"<!doctype html><meta charset=utf-8><title>curveflow serve</title>"
                f"<h1>curveflow serve</h1><p>{html_text.escape(message)}</p>").encode()
        kind = b"text/html; charset=utf-8"
    else:
        body = json.dumps({"error": code, "message": message}).encode()
        kind = b"application/json"
    await send({"type": "http.response.start", "status": status,
                "headers": [(b"content-type", kind),
                            (b"content-length", str(len(body)).encode())]})
    await send({"type": "http.response.body", "body": body})
