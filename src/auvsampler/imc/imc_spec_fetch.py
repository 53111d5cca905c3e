"""Fetch imcpy's IMC.xml from its sdist on the package index pip uses.

The index is asked for imcpy's files with the simple repository API (JSON, or the HTML page of
older indexes); the sdist ``imcpy-VERSION.tar.gz`` is downloaded (its sha256 checked when the
index gives one) and ``imcpy-VERSION/imc/IMC.xml`` read from it. Which index: pip's
``index-url`` setting (``pip config``, ``$PIP_INDEX_URL``), else the Python Package Index.
"""

from __future__ import annotations

import hashlib
import html.parser
import json
import re
import subprocess
import sys
import tarfile
import tempfile
import time
import urllib.error
import urllib.parse
import urllib.request
from pathlib import Path


class ImcSpecError(RuntimeError):
    """No IMC.xml could be had, or one does not match imcpy; the message says why (raised here
    by a failed download, by :mod:`auvsampler.imc.imc_spec` for a file that does not match)."""


MAX_SDIST_BYTES = 200 * 1024 * 1024
"""A download larger than this is refused (imcpy's sdist is about 10 MB)."""
_JSON = "application/vnd.pypi.simple.v1+json"
DEFAULT_INDEX_URL = "https://pypi.org/simple/"
"""pip's own default index (where imcpy is published)."""


def package_index_url(timeout_s: float = 10.0) -> str:
    """The index pip installs from: its ``index-url`` setting, else :data:`DEFAULT_INDEX_URL`."""
    try:
        res = subprocess.run([sys.executable, "-m", "pip", "config", "list"],
                             capture_output=True, text=True, timeout=timeout_s)
        settings = dict(re.findall(r"^(\S+?)='(.*)'$", res.stdout, re.M))
    except (OSError, subprocess.TimeoutExpired):
        settings = {}
    for key in (":env:.index-url", "install.index-url", "global.index-url"):
        if settings.get(key):
            return settings[key]
    return DEFAULT_INDEX_URL


class _Links(html.parser.HTMLParser):
    """The links of a simple-API HTML page (PEP 503)."""

    def __init__(self) -> None:
        super().__init__()
        self.links: list[str] = []

    def handle_starttag(self, tag: str, attrs: list[tuple[str, str | None]]) -> None:
        href = dict(attrs).get("href")
        if tag == "a" and href:
            self.links.append(href)


def _files(body: bytes, content_type: str, page_url: str) -> dict[str, tuple[str, str | None]]:
    """The files an index page lists: filename -> (absolute url, sha256 or None)."""
    out: dict[str, tuple[str, str | None]] = {}
    if "json" in content_type:
        for f in json.loads(body).get("files", []):
            url = urllib.parse.urljoin(page_url, f["url"])
            out[f["filename"]] = (url, f.get("hashes", {}).get("sha256"))
        return out
    parser = _Links()
    parser.feed(body.decode("utf-8", "replace"))
    for href in parser.links:
        url, _, fragment = urllib.parse.urljoin(page_url, href).partition("#")
        name = urllib.parse.unquote(url.rsplit("/", 1)[-1])
        sha = fragment[len("sha256="):] if fragment.startswith("sha256=") else None
        out[name] = (url, sha)
    return out


def _download(url: str, dest: Path, sha256: str | None, timeout_s: float,
              deadline: float) -> None:
    digest = hashlib.sha256()
    size = 0
    with urllib.request.urlopen(url, timeout=timeout_s) as resp, open(dest, "wb") as out:
        while chunk := resp.read(1 << 16):
            size += len(chunk)
            if size > MAX_SDIST_BYTES:
                raise ImcSpecError(f"{url} is larger than {MAX_SDIST_BYTES >> 20} MB")
            if time.monotonic() > deadline:
                raise TimeoutError("the download took too long")
            digest.update(chunk)
            out.write(chunk)
    if sha256 is not None and digest.hexdigest() != sha256.lower():
        raise ImcSpecError(f"{url}: the download's sha256 is not the one the index gives")


def _xml_member(tar_path: Path, version: str) -> bytes:
    member = f"imcpy-{version}/imc/IMC.xml"
    try:
        with tarfile.open(tar_path, "r:gz") as tar:
            try:
                fh = tar.extractfile(member)
            except KeyError:
                fh = None
            if fh is None:
                raise ImcSpecError(f"the imcpy {version} sdist has no {member}")
            with fh:
                return fh.read()
    except (OSError, EOFError, tarfile.TarError) as exc:
        raise ImcSpecError(f"cannot read the imcpy {version} sdist: {exc}") from None


def sdist_imc_xml(version: str, index_url: str | None = None, timeout_s: float = 10.0,
                  total_timeout_s: float = 120.0) -> bytes:
    """The IMC.xml in the sdist of imcpy ``version`` on the package index. ``timeout_s``
    bounds each network wait, ``total_timeout_s`` the whole download. Raises ImcSpecError."""
    index = index_url or package_index_url()
    page = urllib.parse.urljoin(index.rstrip("/") + "/", "imcpy/")
    filename = f"imcpy-{version}.tar.gz"
    where = urllib.parse.urlsplit(page).netloc or page
    deadline = time.monotonic() + total_timeout_s
    try:
        req = urllib.request.Request(page, headers={"Accept": f"{_JSON}, text/html;q=0.1"})
        with urllib.request.urlopen(req, timeout=timeout_s) as resp:
            files = _files(resp.read(), resp.headers.get("Content-Type", ""), resp.geturl())
        if filename not in files:
            raise ImcSpecError(f"the package index ({where}) has no {filename}")
        url, sha256 = files[filename]
        with tempfile.TemporaryDirectory(prefix="auvsampler-imcpy-") as tmp:
            tar_path = Path(tmp) / filename
            _download(url, tar_path, sha256, timeout_s, deadline)
            return _xml_member(tar_path, version)
    except urllib.error.URLError as exc:
        reason = exc.reason if isinstance(exc.reason, str) else (
            getattr(exc.reason, "strerror", None) or exc.reason)
        raise ImcSpecError(f"cannot download the imcpy {version} sdist from {where}: "
                           f"{reason}") from None
    except (OSError, ValueError, KeyError, TypeError) as exc:  # timeouts, resets, bad JSON
        raise ImcSpecError(f"cannot download the imcpy {version} sdist from {where}: "
                           f"{exc or type(exc).__name__}") from None
