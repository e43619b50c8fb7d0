"""The live page's HTTP, pure (no I/O): a request head parsed, the response `route` gives it
(GET only, anything else 405; the page and its assets from the package's `web_assets`; the
fleet's snapshot as JSON at `api/fleet`; the live stream's head at `api/stream`), and the
Server-Sent Events the stream carries (`guidance.tools.web_page` is the server).
"""

from __future__ import annotations

import email.utils
import importlib.resources
import json
from collections.abc import Mapping
from dataclasses import dataclass

from guidance import __version__
from guidance.tools.web_fleet import Fleet, JsonObject

DEFAULT_LISTEN = "127.0.0.1:8090"
"""Where `guidance web` serves unless told otherwise: loopback only."""


def to_json(value: object) -> str:
    """Compact JSON; telemetry numbers are finite, so NaN never has to be written."""
    return json.dumps(value, separators=(",", ":"), allow_nan=False)


def sse_event(name: str, data: object) -> bytes:
    """One Server-Sent Event carrying `data` as JSON (one line: JSON has no raw newline)."""
    return f"event: {name}\ndata: {to_json(data)}\n\n".encode()


# Requests and responses.

CONTENT_TYPES = {
    ".html": "text/html; charset=utf-8",
    ".js": "text/javascript; charset=utf-8",
    ".css": "text/css; charset=utf-8",
    ".json": "application/json",
    ".png": "image/png",
    ".svg": "image/svg+xml",
    "": "text/plain; charset=utf-8",
}
"""Content types of the assets, by file suffix."""

ASSET_ROUTES = {
    "/": "index.html",
    "/index.html": "index.html",
    "/app.js": "app.js",
    "/app.css": "app.css",
    "/uplot/uPlot.iife.min.js": "uplot/uPlot.iife.min.js",
    "/uplot/uPlot.min.css": "uplot/uPlot.min.css",
    "/uplot/LICENSE": "uplot/LICENSE",
}
"""Request paths of the shipped assets and their files under `web_assets`."""

FLEET_PATH = "/api/fleet"
STREAM_PATH = "/api/stream"
BLUEOS_PATH = "/register_service"
"""BlueOS's helper asks every port for this, and lists the page in its menu if it answers."""

STATUS_TEXT = {
    200: "OK",
    400: "Bad Request",
    404: "Not Found",
    405: "Method Not Allowed",
    431: "Request Header Fields Too Large",
    503: "Service Unavailable",
}

SECURITY_HEADERS = (
    ("X-Content-Type-Options", "nosniff"),
    ("Referrer-Policy", "no-referrer"),
    (
        "Content-Security-Policy",
        "default-src 'self'; style-src 'self' 'unsafe-inline'; img-src 'self' data:",
    ),
)


@dataclass(frozen=True)
class RequestHead:
    method: str
    path: str
    version: str
    headers: dict[str, str]


class BadRequestError(ValueError):
    """A request this server cannot read; `status` says how to answer it."""

    def __init__(self, problem: str, status: int = 400) -> None:
        super().__init__(problem)
        self.status = status


def parse_request_head(head: bytes) -> RequestHead:
    """The request line and headers of `head` (up to and without the blank line)."""
    try:
        text = head.decode("ascii")
    except UnicodeDecodeError as exc:
        raise BadRequestError("request head is not ASCII") from exc
    lines = text.split("\r\n")
    parts = lines[0].split(" ")
    if len(parts) != 3 or not parts[2].startswith("HTTP/1.") or not parts[1]:
        raise BadRequestError(f"malformed request line {lines[0][:80]!r}")
    method, target, version = parts
    if not method.isalpha() or not method.isupper():
        raise BadRequestError(f"malformed method {method[:20]!r}")
    headers: dict[str, str] = {}
    for line in lines[1:]:
        if not line:
            continue
        name, colon, value = line.partition(":")
        if not colon or not name or name != name.strip():
            raise BadRequestError(f"malformed header line {line[:80]!r}")
        headers[name.lower()] = value.strip()
    path = target.split("?", 1)[0].split("#", 1)[0]
    return RequestHead(method, path, version, headers)


@dataclass(frozen=True)
class Response:
    """A whole response, or (`stream`) the head of the live stream."""

    status: int
    content_type: str = "text/plain; charset=utf-8"
    body: bytes = b""
    headers: tuple[tuple[str, str], ...] = ()
    stream: bool = False

    def head_bytes(self, now_unix_s: float) -> bytes:
        lines = [
            f"HTTP/1.1 {self.status} {STATUS_TEXT.get(self.status, 'Unknown')}",
            f"Date: {email.utils.formatdate(now_unix_s, usegmt=True)}",
            "Server: guidance-web",
            f"Content-Type: {self.content_type}",
            "Connection: close",
        ]
        if not self.stream:
            lines.append(f"Content-Length: {len(self.body)}")
        lines += [f"{name}: {value}" for name, value in (*SECURITY_HEADERS, *self.headers)]
        return ("\r\n".join(lines) + "\r\n\r\n").encode("latin-1")

    def to_bytes(self, now_unix_s: float) -> bytes:
        return self.head_bytes(now_unix_s) + self.body


def text_response(status: int, text: str, *headers: tuple[str, str]) -> Response:
    return Response(status, body=(text + "\n").encode(), headers=headers)


def json_response(value: object) -> Response:
    return Response(
        200, "application/json", to_json(value).encode(), (("Cache-Control", "no-store"),)
    )


def blueos_service(port: int) -> JsonObject:
    """What BlueOS's helper reads at `register_service` to list the page."""
    return {
        "name": "UUV guidance",
        "description": "Live view of the guidance service's vehicles: mission, track, state, "
        "events and commands (read only).",
        "icon": "mdi-map-marker-path",
        "company": "uuv-guidance",
        "version": __version__,
        "webpage": "",
        "api": "",
        "works_in_relative_paths": True,
        "port": port,
    }


class Assets:
    """The page's files, read once from the package."""

    def __init__(self, files: Mapping[str, bytes] | None = None) -> None:
        if files is None:
            root = importlib.resources.files("guidance.tools") / "web_assets"
            files = {
                name: (root / name).read_bytes() for name in sorted(set(ASSET_ROUTES.values()))
            }
        self.files = dict(files)

    def response(self, name: str) -> Response:
        suffix = "." + name.rsplit(".", 1)[1] if "." in name.rsplit("/", 1)[-1] else ""
        content_type = CONTENT_TYPES.get(suffix, CONTENT_TYPES[""])
        cache = "no-cache" if name in ("index.html", "app.js", "app.css") else "max-age=86400"
        return Response(200, content_type, self.files[name], (("Cache-Control", cache),))


def route(head: RequestHead, fleet: Fleet, assets: Assets, port: int) -> Response:
    """The response to a request (pure); `Response.stream` for the live stream."""
    if head.method != "GET":
        return text_response(
            405, f"{head.method} is not allowed: this page is read only", ("Allow", "GET")
        )
    if head.path in ASSET_ROUTES:
        return assets.response(ASSET_ROUTES[head.path])
    if head.path == FLEET_PATH:
        return json_response(fleet.snapshot())
    if head.path == BLUEOS_PATH:
        return json_response(blueos_service(port))
    if head.path == STREAM_PATH:
        return Response(
            200,
            "text/event-stream; charset=utf-8",
            headers=(("Cache-Control", "no-store"), ("X-Accel-Buffering", "no")),
            stream=True,
        )
    return text_response(404, f"nothing at {head.path[:200]}")


def parse_listen(text: str) -> tuple[str, int]:
    """`HOST:PORT` (`[V6]:PORT` for IPv6) as (host, port); ValueError if malformed."""
    host, colon, port_text = text.rpartition(":")
    if not colon or not host or not port_text.isdigit() or int(port_text) > 65535:
        raise ValueError(f"--listen wants HOST:PORT, e.g. {DEFAULT_LISTEN}; got {text!r}")
    if host.startswith("[") and host.endswith("]"):
        host = host[1:-1]
    return host, int(port_text)


# The server.
