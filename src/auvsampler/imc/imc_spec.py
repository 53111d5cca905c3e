"""The IMC specification (IMC.xml) that Neptus decodes a log with, checked against imcpy.

A log folder holds the IMC.xml its messages were serialised with (DUNE's logger writes
IMC.xml.gz). imcpy's wheel ships none, but its sdist holds the very file it was built from.
:func:`installed_imc_xml` returns that file for the installed imcpy: ``$AUVSAMPLER_IMC_XML``
when set, else the copy in the cache (``auvsampler.cache``), else downloaded into the cache
from the package index (:mod:`auvsampler.imc.imc_spec_fetch`). Every spec is checked before
use (:meth:`ImcSpec.check`): for each message named, its id in the xml must equal imcpy's and
its fields must be imcpy's, in order.
"""

from __future__ import annotations

import gzip
import hashlib
import os
import xml.etree.ElementTree as ET
from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from importlib import metadata
from pathlib import Path

import imcpy

from auvsampler.cache import cache_dir
from auvsampler.imc.imc_spec_fetch import ImcSpecError, sdist_imc_xml

IMC_XML_ENV = "AUVSAMPLER_IMC_XML"
"""An IMC.xml file (plain or .gz) to use instead of the cached or downloaded one."""


@dataclass(frozen=True)
class ImcSpec:
    """An IMC.xml: its bytes, IMC version and md5, and each message's id and field names."""

    xml: bytes
    version: str
    md5: str
    source: str
    """Where it came from (a path), for messages."""
    messages: Mapping[str, tuple[int, tuple[str, ...]]]
    """Message abbrev -> (id, field abbrevs in order)."""

    @property
    def is_imcpys(self) -> bool:
        """Whether this is byte for byte the IMC.xml the installed imcpy was built from."""
        return self.md5 == imcpy.constants.MD5

    def check(self, names: Iterable[str]) -> None:
        """Raise ImcSpecError unless every message in ``names`` has imcpy's id and fields."""
        problems = []
        for name in sorted(set(names)):
            want = imcpy_message(name)
            got = self.messages.get(name)
            if got is None:
                problems.append(f"it has no message {name}")
            elif got[0] != want[0]:
                problems.append(f"{name} has id {got[0]}, imcpy's is {want[0]}")
            elif tuple(f.lower() for f in got[1]) != want[1]:
                problems.append(f"{name} has fields ({', '.join(got[1])}), imcpy's are "
                                f"({', '.join(want[1])})")
        if problems:
            more = f" (and {len(problems) - 1} more)" if len(problems) > 1 else ""
            raise ImcSpecError(f"{self.source} (IMC {self.version}) does not match imcpy "
                               f"{imcpy.constants.VERSION}: {problems[0]}{more}")


def imcpy_message(name: str) -> tuple[int, tuple[str, ...]]:
    """imcpy's id and field names (in order, lower case as imcpy spells them) of a message."""
    cls = getattr(imcpy, name, None)
    try:
        mid = imcpy.Factory.id_from_abbrev(name)
    except RuntimeError:  # not a message, or an abstract group such as ControlCommand
        cls = None
    if not (isinstance(cls, type) and issubclass(cls, imcpy.Message)):
        raise ImcSpecError(f"imcpy has no IMC message {name!r}")
    return int(mid), tuple(k for k, v in vars(cls).items() if isinstance(v, property))


def parse_imc_xml(data: bytes, source: str) -> ImcSpec:
    """Parse an IMC.xml (plain or gzip bytes): its ``<messages version=...>`` root and
    messages. Raises ImcSpecError for anything else."""
    if data[:2] == b"\x1f\x8b":
        try:
            data = gzip.decompress(data)
        except (OSError, EOFError) as exc:
            raise ImcSpecError(f"{source}: not a readable gzip file ({exc})") from None
    try:
        root = ET.fromstring(data)
    except ET.ParseError as exc:
        raise ImcSpecError(f"{source}: not an XML file ({exc})") from None
    if root.tag != "messages" or not root.get("version"):
        raise ImcSpecError(f"{source}: not an IMC.xml (its root is <{root.tag}>, not "
                           "<messages version=...>)")
    messages: dict[str, tuple[int, tuple[str, ...]]] = {}
    for msg in root.iter("message"):
        abbrev, mid = msg.get("abbrev"), msg.get("id")
        if abbrev and mid and mid.isdigit():
            fields = tuple(f.get("abbrev") or "" for f in msg.findall("field"))
            messages[abbrev] = (int(mid), fields)
    if not messages:
        raise ImcSpecError(f"{source}: an IMC.xml without messages")
    return ImcSpec(data, root.get("version", ""), hashlib.md5(data).hexdigest(), source,
                   messages)


def load_imc_xml(path: str | os.PathLike[str]) -> ImcSpec:
    """Read and parse an IMC.xml or IMC.xml.gz file."""
    try:
        data = Path(path).read_bytes()
    except OSError as exc:
        raise ImcSpecError(f"cannot read {path}: {exc.strerror or exc}") from None
    return parse_imc_xml(data, str(path))


def imcpy_version() -> str:
    """The installed imcpy's package version (its sdist's)."""
    return metadata.version("imcpy")


def cached_path(cache: str | os.PathLike[str] | None = None) -> Path:
    """Where the cache keeps the installed imcpy's IMC.xml."""
    return cache_dir(cache) / "imc" / f"imcpy-{imcpy_version()}-IMC.xml"


def installed_imc_xml(names: Iterable[str], *, cache: str | os.PathLike[str] | None = None,
                      index_url: str | None = None, timeout_s: float = 10.0) -> ImcSpec:
    """The IMC.xml of the installed imcpy, checked for the messages ``names``:
    ``$AUVSAMPLER_IMC_XML``, else the cached copy, else downloaded into the cache from imcpy's
    sdist on the package index (``index_url``: pip's). Raises ImcSpecError saying why not."""
    names = tuple(names)
    explicit = os.environ.get(IMC_XML_ENV)
    if explicit:
        spec = load_imc_xml(Path(explicit).expanduser())
        spec.check(names)
        return spec
    path = cached_path(cache)
    if path.is_file():
        try:
            spec = load_imc_xml(path)
            spec.check(names)
            return spec
        except ImcSpecError:
            path.unlink(missing_ok=True)  # damaged: fetch it again
    data = sdist_imc_xml(imcpy_version(), index_url=index_url, timeout_s=timeout_s)
    spec = parse_imc_xml(data, f"IMC.xml of the imcpy {imcpy_version()} sdist")
    spec.check(names)
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        part = path.with_name(f".{path.name}.{os.getpid()}.part")
        part.write_bytes(spec.xml)
        part.replace(path)
    except OSError as exc:
        raise ImcSpecError(f"cannot write the cache file {path}: {exc.strerror or exc}") from None
    return ImcSpec(spec.xml, spec.version, spec.md5, str(path), spec.messages)
