"""A stand-in IMC.xml made from imcpy itself, so tests need neither the network nor LSTS's file.

It has the root Neptus expects and, for every message imcpy knows, its id and field abbrevs;
nothing else (no types, units or descriptions).
"""

from __future__ import annotations

import gzip
import io
import tarfile
from collections.abc import Iterable
from pathlib import Path
from xml.sax.saxutils import quoteattr

import imcpy

from auvsampler.imc.imc_spec import imcpy_message


def imcpy_message_names() -> list[str]:
    """Every IMC message type imcpy has."""
    names = []
    for name, cls in vars(imcpy).items():
        if isinstance(cls, type) and issubclass(cls, imcpy.Message):
            try:
                imcpy.Factory.id_from_abbrev(name)
            except RuntimeError:  # Message itself and abstract groups (ControlCommand, ...)
                continue
            names.append(name)
    return sorted(names)


def fake_imc_xml(names: Iterable[str] | None = None, version: str = "5.4.30",
                 changes: dict[str, tuple[int, tuple[str, ...]]] | None = None) -> bytes:
    """An IMC.xml of ``names`` (default: all) as imcpy has them; ``changes`` replaces the id and
    fields of some."""
    lines = ['<?xml version="1.0" encoding="UTF-8"?>',
             f'<messages name="IMC" long-name="Inter Module Communication" version="{version}">']
    for name in names or imcpy_message_names():
        mid, fields = (changes or {}).get(name) or imcpy_message(name)
        lines.append(f"  <message id=\"{mid}\" name={quoteattr(name)} abbrev={quoteattr(name)}>")
        lines += [f"    <field name={quoteattr(f)} abbrev={quoteattr(f)} type=\"uint8_t\"/>"
                  for f in fields]
        lines.append("  </message>")
    lines.append("</messages>")
    return ("\n".join(lines) + "\n").encode()


def fake_sdist(path: Path, version: str, xml: bytes) -> Path:
    """A tar.gz laid out like imcpy's sdist: ``imcpy-VERSION/imc/IMC.xml`` and a README."""
    with tarfile.open(path, "w:gz") as tar:
        for name, data in ((f"imcpy-{version}/README.md", b"imcpy\n"),
                           (f"imcpy-{version}/imc/IMC.xml", xml)):
            info = tarfile.TarInfo(name)
            info.size = len(data)
            tar.addfile(info, io.BytesIO(data))
    return path


def gunzip(path: Path) -> bytes:
    return gzip.decompress(path.read_bytes())
