"""Received IMC messages that imcpy's own handlers cannot digest, found before they reach them.

imcpy parses an Announce's services and an EntityList report's ``label=id`` list itself; a
malformed one (random bytes that happen to decode, a broken or hostile system) raises inside
its handler. :func:`malformed` names what is wrong so the actor drops such a message with a
debug line instead of logging a traceback.
"""

from __future__ import annotations

import imcpy
from imcpy.node import IMCService

_REPORT = imcpy.EntityList.OperationEnum.REPORT


def malformed(msg: imcpy.Message) -> str | None:
    """Why imcpy's handlers could not take ``msg`` (None: they can)."""
    if isinstance(msg, imcpy.EntityList) and msg.op == _REPORT:
        for item in str(msg.list).split(";"):
            label, sep, value = item.partition("=")
            if not sep or not value.strip().lstrip("-").isdigit():
                return f"EntityList item {item[:40]!r} is not LABEL=ID"
    elif isinstance(msg, imcpy.Announce):
        for service in str(msg.services).split(";"):
            try:
                IMCService.from_url(service)
            except ValueError as exc:
                return f"Announce service {service[:40]!r}: {exc}"
    return None
