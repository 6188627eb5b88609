"""The bundled Rerun web viewer served from pm1r's own address, ``/rerun/``: a reverse proxy to the viewer that
``pm1r serve --rerun`` runs on loopback, so any browser that reaches the dashboard reaches the viewer too.

Its page carries inline scripts and styles: its answer has a Content-Security-Policy of its own that allows those
scripts by their SHA-256 (and no other), WebAssembly, and this server alone for everything it fetches (the
fonts and analytics it would load from the internet are not allowed: an offline classroom has none of them).
Its files (the 43 MB WebAssembly among them) are the viewer of the installed rerun-sdk: fetched from it once into
the data directory (``rerun/web/<version>/``), compressed there once (gzip: the WebAssembly is 14 MB), sent from
there at the bulk pace (``server.services.bulk``), cached by the browser for a day under that version's ETag, so a
student downloads the viewer once, not once per run."""

from __future__ import annotations

import asyncio
import base64
import gzip
import hashlib
import os
import re
from importlib.metadata import version
from pathlib import Path

import httpx
from fastapi import HTTPException, Request
from fastapi.responses import RedirectResponse, Response

from server.recording.viewer import BundledViewer
from server.services.bulk import BulkPacer

_INLINE = re.compile(rb"<script>(.*?)</script>", re.S)
PAGE = "index.html"
ASSET_MAX_AGE_S = 86400
_PACKED = {".wasm", ".js", ".css", ".json", ".svg", ".html"}  # the files worth compressing (not the images)
_PATH = re.compile(r"^[A-Za-z0-9_.-]*$")  # the viewer's files are flat: index.html, re_viewer.js, its .wasm, icons


def page_csp(html: bytes) -> str:
    """The viewer page's policy: its own inline scripts by hash, nothing from another origin."""
    hashes = " ".join(f"'sha256-{base64.b64encode(hashlib.sha256(s).digest()).decode()}'"
                      for s in _INLINE.findall(html))
    return (f"default-src 'self'; script-src 'self' {hashes} 'wasm-unsafe-eval'; style-src 'self' 'unsafe-inline'; "
            "img-src 'self' data: blob:; connect-src 'self'; font-src 'self'; worker-src 'self' blob:; "
            "object-src 'none'; base-uri 'self'; form-action 'self'; frame-ancestors 'self'")


class ViewerProxy:
    """GETs of ``/rerun/<file>`` answered from the loopback viewer (one HTTP client, its connections kept)."""

    def __init__(self, viewer: BundledViewer, cache: Path, bulk: BulkPacer) -> None:
        self.viewer = viewer
        self.bulk = bulk
        self.client = httpx.AsyncClient(base_url=viewer.web_origin, timeout=httpx.Timeout(30.0, read=120.0))
        sdk = version("rerun-sdk")
        self.etag = f'"rerun-sdk-{sdk}"'
        self.etag_gz = f'"rerun-sdk-{sdk}-gzip"'  # (the compressed answer is another representation: its own tag)
        self.cache = cache / sdk  # the viewer's files as this rerun-sdk serves them, each fetched once
        self._fetching: dict[str, asyncio.Lock] = {}

    async def close(self) -> None:
        await self.client.aclose()

    async def get(self, path: str, request: Request) -> Response:
        if not _PATH.match(path) or path.startswith("."):
            raise HTTPException(404, f"/rerun/{path[:80]}: not a file of the Rerun viewer")
        name = path or PAGE
        gz = "gzip" in request.headers.get("accept-encoding", "") and Path(name).suffix in _PACKED
        etag = self.etag_gz if gz else self.etag
        if name != PAGE and request.headers.get("if-none-match") == etag:
            return Response(status_code=304, headers={"ETag": etag, "Vary": "Accept-Encoding"})
        if name == PAGE:
            html, media = await self._fetch(name)
            return Response(html, media_type=media, headers={"Content-Security-Policy": page_csp(html),
                                                             "Cache-Control": "no-cache"})
        file = await self._cached(name)
        headers = {"Cache-Control": f"public, max-age={ASSET_MAX_AGE_S}", "ETag": etag, "Vary": "Accept-Encoding"}
        if gz:
            headers["Content-Encoding"] = "gzip"
        return self.bulk.file(file.with_name(file.name + ".gz") if gz else file,
                              _MEDIA.get(file.suffix, "application/octet-stream"), headers)

    async def prefetch(self, names: tuple[str, ...] = ("re_viewer_bg.wasm", "re_viewer.js"), tries: int = 60) -> None:
        """The viewer's large files into the cache, compressed, now (the server's start), so that the first
        student to open the viewer does not wait for them; a viewer not answering yet is asked again, every
        0.5 s, ``tries`` times in all."""
        for name in names:
            for _ in range(tries):
                try:
                    await self._cached(name)
                    break
                except HTTPException as exc:
                    if exc.status_code == 404:
                        break  # (not a file of this viewer's version)
                    await asyncio.sleep(0.5)

    async def _fetch(self, name: str) -> tuple[bytes, str]:
        try:
            r = await self.client.get("/" + name)
        except httpx.HTTPError as exc:
            raise HTTPException(503, f"the Rerun viewer on {self.viewer.web_origin} does not answer ({exc!r}); "
                                     "restart pm1r serve --rerun") from None
        if r.status_code != 200:
            raise HTTPException(404, f"/rerun/{name}: not a file of the Rerun viewer")
        return r.content, r.headers.get("content-type", "application/octet-stream")

    async def _cached(self, name: str) -> Path:
        """The file in the cache, fetched from the viewer the first time (once, however many ask at once), with its
        compressed copy beside it (``<name>.gz``) if it is worth one."""
        path = self.cache / name
        packed = path.with_name(name + ".gz") if path.suffix in _PACKED else path
        if path.is_file() and packed.is_file():
            return path
        async with self._fetching.setdefault(name, asyncio.Lock()):
            if not path.is_file():
                data, _ = await self._fetch(name)
                await asyncio.to_thread(_write, path, data)
            if not packed.is_file():  # (3 s for the WebAssembly, once, in a thread)
                await asyncio.to_thread(lambda: _write(packed, gzip.compress(path.read_bytes(), 6, mtime=0)))
        return path


_MEDIA = {".wasm": "application/wasm", ".js": "text/javascript", ".png": "image/png", ".ico": "image/x-icon",
          ".html": "text/html", ".css": "text/css", ".json": "application/json", ".svg": "image/svg+xml"}


def _write(path: Path, data: bytes) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    tmp.write_bytes(data)
    os.replace(tmp, path)


async def viewer_file(path: str, request: Request) -> Response:
    """``/rerun/<file>`` (anyone: the viewer's own files), 404 when the server runs no viewer."""
    proxy: ViewerProxy | None = getattr(request.app.state, "viewer_proxy", None)
    if proxy is None:
        raise HTTPException(404, "this server runs no Rerun viewer: start it with pm1r serve --rerun")
    return await proxy.get(path, request)


async def viewer_root(request: Request) -> Response:
    """``/rerun`` -> ``/rerun/`` (the viewer's files are named relative to its page), the query kept."""
    query = f"?{request.url.query}" if request.url.query else ""
    return RedirectResponse(f"/rerun/{query}", status_code=307)


__all__ = ["ViewerProxy", "page_csp", "viewer_file", "viewer_root"]
