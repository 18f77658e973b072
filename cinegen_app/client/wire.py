"""viser's websocket wire format: frame decoding, message encoding, URLs and version negotiation.

Server -> client frames are zstd-compressed msgpack with out-of-band binary buffers; client ->
server frames are plain msgpack; a `.viser` scene recording (viser's scene serializer, what
`cinegen publish` writes) holds the same messages with their times. docs/viser-wire.md
describes the formats and their sources.
Written by hand: viser ships only a browser client, and importing viser's server-side message
classes would tie the client to the server's process and version.
"""

from __future__ import annotations

import importlib.metadata
import re
from typing import Any
from urllib.parse import unquote, urlsplit, urlunsplit

import msgspec  # viser's own msgpack codec: the client needs nothing viser does not bring
import numpy as np
import zstandard

from .errors import ClientError

#: What viser puts in the close reason when the subprotocol versions differ.
_MISMATCH = re.compile(r"Client:\s*'?([^,']*)'?,\s*Server:\s*'?([^\s']+)'?")


def default_viser_version() -> str:
    """The installed viser's version (the subprotocol is ``viser-v<version>``)."""
    try:
        return importlib.metadata.version("viser")
    except importlib.metadata.PackageNotFoundError:  # pragma: no cover - viser is a dependency
        return "1.1.1"


def subprotocol(version: str) -> str:
    """The websocket subprotocol a server of this viser version accepts."""
    return f"viser-v{version}"


def server_version_in(close_reason: str) -> str | None:
    """The server's viser version named in a version-mismatch close reason, if any."""
    m = _MISMATCH.search(close_reason)
    return m.group(2) if m else None


def ws_url(url: str, token: str | None = None) -> str:
    """The websocket URL of a server URL (http://, https://, ws://, wss:// or bare host:port): its
    `?websocket=` parameter when it has one (as viser's page does: an operator URL), else the
    page's own address; `token` joins the query (the operator token, docs/sharing.md)."""
    parts = urlsplit(url if "://" in url else "ws://" + url)
    if parts.query.startswith("websocket="):
        return ws_url(unquote(parts.query[len("websocket="):]), token)
    scheme = {"http": "ws", "https": "wss", "ws": "ws", "wss": "wss"}.get(parts.scheme)
    if scheme is None:
        raise ClientError(f"not a server URL: {url!r}")
    query = parts.query if token is None else "&".join(q for q in (parts.query, f"token={token}") if q)
    return urlunsplit((scheme, parts.netloc, parts.path or "/", query, ""))


def encode_message(message: dict) -> bytes:
    """One client -> server frame: the message dict as msgpack (no compression, no envelope)."""
    return msgspec.msgpack.encode(message)


def _resolve_binary(obj: Any, buffers: list[memoryview]) -> Any:
    """Replace ``{"__binary_index": i, "dtype": d}`` placeholders by numpy views of buffer i."""
    if isinstance(obj, dict):
        if "__binary_index" in obj and "dtype" in obj and len(obj) == 2:
            return np.frombuffer(buffers[obj["__binary_index"]], dtype=np.dtype(obj["dtype"]))
        return {k: _resolve_binary(v, buffers) for k, v in obj.items()}
    if isinstance(obj, list):
        return [_resolve_binary(v, buffers) for v in obj]
    return obj


def decode_frame(data: bytes) -> tuple[list[dict], float | None]:
    """Decode one server -> client frame into (messages, timestampSec).

    Layout: u64 little-endian uncompressed length, u64 compressed length, the zstd-compressed
    msgpack payload ``{"messages": [...], "timestampSec": t, "binaryBufferLengths": [...]}``, then
    the binary buffers, each starting on an 8-byte boundary of the frame."""
    if len(data) < 16:
        raise ClientError(f"short frame ({len(data)} bytes)")
    raw_len = int.from_bytes(data[0:8], "little")
    comp_len = int.from_bytes(data[8:16], "little")
    inner = zstandard.ZstdDecompressor().decompress(data[16 : 16 + comp_len], max_output_size=raw_len)
    payload = msgspec.msgpack.decode(inner)
    lengths = payload.get("binaryBufferLengths") or ()
    messages = payload.get("messages") or []
    if lengths:
        view = memoryview(data)
        offset = 16 + comp_len
        buffers = []
        for n in lengths:
            offset += (8 - offset % 8) % 8
            buffers.append(view[offset : offset + n])
            offset += n
        messages = [_resolve_binary(m, buffers) for m in messages]
    return messages, payload.get("timestampSec")


def decode_scene_file(data: bytes) -> tuple[list[tuple[float, dict]], float]:
    """Decode a `.viser` scene recording (viser's `StateSerializer.serialize()`) into
    ([(time s, message)], duration s).

    Layout: u64 little-endian length of the inner payload, then the inner payload as one zstd
    stream: u64 msgpack length, the msgpack ``{"durationSeconds", "messages": [[t, message]...],
    "viserVersion", "binaryBufferLengths"}``, then the binary buffers, each starting on an
    8-byte boundary of the inner payload."""
    if len(data) < 8:
        raise ClientError(f"short scene recording ({len(data)} bytes)")
    size = int.from_bytes(data[0:8], "little")
    try:
        inner = zstandard.ZstdDecompressor().decompressobj().decompress(data[8:])
    except zstandard.ZstdError as exc:
        raise ClientError(f"not a viser scene recording: {exc}") from exc
    if len(inner) != size or size < 8:
        raise ClientError(f"scene recording of {len(inner)} bytes, its header says {size}")
    n = int.from_bytes(inner[0:8], "little")
    payload = msgspec.msgpack.decode(inner[8 : 8 + n])
    view = memoryview(inner)
    offset, buffers = 8 + n, []
    for length in payload.get("binaryBufferLengths") or ():
        offset += (8 - offset % 8) % 8
        buffers.append(view[offset : offset + length])
        offset += length
    messages = [(float(t), _resolve_binary(m, buffers)) for t, m in payload.get("messages") or []]
    return messages, float(payload.get("durationSeconds") or 0.0)
