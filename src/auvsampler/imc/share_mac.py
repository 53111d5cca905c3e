"""Message authentication of sharing messages with a fleet key (optional).

IMC over UDP has no authentication. With ``[communication] fleet_key`` (or ``fleet_key_file``)
every sharing HistoricData gets one more item, last: a ``HistoricEvent`` with the text
``auvsampler-mac HEX``, HEX the first 16 bytes of HMAC-SHA256 under the key of the message's
content as the wire holds it (base lat/lon/time as fp32, then per item its sys_id, x, y, z, t
and the event's text or the temperature's fp32 bytes). A receiver with the key refuses a
message without a valid tag; the rest of the message is unchanged, so Neptus and other IMC
tools still read its cells. Without a key nothing is added and nothing is checked.

It protects against forged and altered messages from anything on the network that lacks the
key. It does not hide the data (nothing is encrypted), does not stop a recorded message from
being sent again (cells are kept once by id, so a replayed cell changes nothing, but a
replayed old state can set a peer's position back until its next state), does not tell the
fleet's vehicles apart (any holder of the key can speak for any vehicle of the fleet), and
does not stop a flood (the rate limit of :mod:`auvsampler.agent.peer_checks` does).
"""

from __future__ import annotations

import hashlib
import hmac
import struct
from array import array
from collections.abc import Iterable
from pathlib import Path

from auvsampler.agent import ShareAuthError

MAC_TAG = "auvsampler-mac"
MAC_BYTES = 16
MIN_KEY_CHARS = 16
"""A shorter fleet key is refused: it could be guessed."""

MacItem = tuple[int, int, int, int, int, "str | None", "float | None"]
"""sys_id, x, y, z, t, event text (or None) and temperature (or None; both None: an item of
another kind) of one item."""


def fleet_key(text: str | None, file: str | Path | None) -> bytes | None:
    """The key from the mission's ``fleet_key`` or the file ``fleet_key_file`` names (its text
    without surrounding white space); None without either. ValueError for a short key or an
    unreadable file."""
    if text is not None and file is not None:
        raise ValueError("give communication.fleet_key or fleet_key_file, not both")
    if file is not None:
        try:
            text = Path(file).read_text(encoding="utf-8").strip()
        except (OSError, UnicodeDecodeError) as exc:
            raise ValueError(f"communication.fleet_key_file {file}: cannot read it ({exc})"
                             ) from None
    if text is None:
        return None
    if len(text) < MIN_KEY_CHARS:
        raise ValueError(f"the fleet key must have at least {MIN_KEY_CHARS} characters, "
                         f"got {len(text)}")
    return text.encode("utf-8")


def _fp32(value: float) -> bytes:
    return array("f", (float(value),)).tobytes()


def mac_text(key: bytes, base_lat_rad: float, base_lon_rad: float, base_time_s: float,
             items: Iterable[MacItem]) -> str:
    """The tag item's text for a message of these fields and items."""
    h = hmac.new(key, digestmod=hashlib.sha256)
    h.update(_fp32(base_lat_rad) + _fp32(base_lon_rad) + _fp32(base_time_s))
    for sys_id, x, y, z, t, text, value in items:
        h.update(struct.pack("<Hiiii", int(sys_id) & 0xFFFF, int(x), int(y), int(z), int(t)))
        if text is not None:
            raw = text.encode("utf-8")
            h.update(b"E" + struct.pack("<I", len(raw)) + raw)
        elif value is not None:
            h.update(b"T" + _fp32(value))
        else:
            h.update(b"X")  # an item of another kind: it may not be added or taken away
    return f"{MAC_TAG} {h.digest()[:MAC_BYTES].hex()}"


def check_mac(key: bytes, base_lat_rad: float, base_lon_rad: float, base_time_s: float,
              items: list[MacItem]) -> None:
    """Raise :class:`ShareAuthError` unless the last item is a valid tag of the others."""
    if not items or items[-1][5] is None or not str(items[-1][5]).startswith(MAC_TAG + " "):
        raise ShareAuthError("the message has no fleet-key tag")
    expected = mac_text(key, base_lat_rad, base_lon_rad, base_time_s, items[:-1])
    if not hmac.compare_digest(expected.encode(), str(items[-1][5]).encode()):
        raise ShareAuthError("the message's fleet-key tag does not match its content")
