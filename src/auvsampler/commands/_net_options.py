"""Argument types shared by the commands that talk IMC or TCP on loopback."""

from __future__ import annotations

import argparse
import ipaddress


def port(text: str) -> int:
    """A UDP/TCP port number, 0..65535 (0: any free port)."""
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a port number 0..65535, got {text!r}") from None
    if not 0 <= value <= 65535:
        raise argparse.ArgumentTypeError(f"expected a port number 0..65535, got {text!r}")
    return value


def imc_address(text: str) -> int:
    """An IMC address for a system of our own: 1..0xFFFE, decimal or 0x-hex."""
    try:
        value = int(text, 0)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not an integer IMC id: {text!r} (e.g. 0x00D1)") from None
    if not 0 < value < 0xFFFF:
        raise argparse.ArgumentTypeError(f"IMC id {text} outside 1..0xFFFE")
    return value


def host_port(text: str) -> tuple[str, int]:
    """``[HOST:]PORT``; the host defaults to 127.0.0.1."""
    host, sep, number = text.rpartition(":")
    if not sep:
        host, number = "127.0.0.1", text
    return host or "127.0.0.1", port(number)


def _is_loopback(host: str) -> bool:
    try:
        return ipaddress.ip_address(host).is_loopback
    except ValueError:
        return host == "localhost"


def loopback_host_port(text: str) -> tuple[str, int]:
    """``[HOST:]PORT`` on this machine: HOST is 127.x.x.x, ::1 or localhost."""
    host, number = host_port(text)
    if not _is_loopback(host):
        raise argparse.ArgumentTypeError(
            f"{text!r} is not on this machine; only loopback addresses are used (127.0.0.1, "
            "localhost), e.g. 127.0.0.1:30100 or just the port")
    return host, number
