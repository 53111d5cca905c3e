"""The sharing wire format without IMC objects: for a carrier that never leaves the process.

:class:`PacketCodec` makes the messages :func:`~auvsampler.imc.peer_codec.encode_share` makes
(same grouping into messages, same items in the same order) as light :class:`PacketMessage`
objects holding each ``HistoricData`` field as the wire holds it: fp32 base and temperatures,
whole-second time offsets from the 1024-s time base, whole-metre offsets from the grid-centre
base, depths (a cell's: its layer's) in decimetres. Decoding one gives bit for bit what
decoding the serialised ``HistoricData`` gives, and :meth:`PacketCodec.size_bytes` is its
serialised size, computed from the IMC layout. The fast simulator carries these: its link
studies count the actor's bytes without building and serialising imcpy messages.
"""

from __future__ import annotations

import math
from array import array
from collections.abc import Sequence
from typing import Any, NamedTuple

from auvsampler.agent import PeerStatus, SharedCell, ShareFormatError, SharePacket
from auvsampler.grid import MissionGrid
from auvsampler.imc.peer_codec import (
    INT16_MAX,
    STATE_TAG,
    _base,
    _offset_m,
    _state_text,
    _z_dm,
    base_east_north,
    base_time_s,
    cell_runs,
    checked_cells,
    read_share_items,
    run_marker,
    share_groups,
    state_at,
    state_item,
)
from auvsampler.imc.share_mac import MacItem, check_mac, mac_text

_STATE_PREFIX = STATE_TAG + " "
HISTORIC_DATA_BYTES = 36
"""A HistoricData without items: IMC header 20, base_lat/base_lon/base_time 3 x 4, the item
count 2, footer (CRC) 2."""
TEMPERATURE_SAMPLE_BYTES = 19
"""One HistoricSample holding a Temperature: message id 2, sys_id 2, priority 1, x/y/z/t 4 x 2,
the inline message's id 2 and its value 4."""
EVENT_SAMPLE_BYTES = 18
"""One HistoricSample holding a HistoricEvent, without its text: as a Temperature sample but
for the event's text length 2 and type 1 in place of the value."""


def _fp32(value: float) -> float:
    """``value`` as IMC's fp32 field holds it (out of range: infinite, as imcpy stores it)."""
    return array("f", (value,))[0]


class PacketSample(NamedTuple):
    """One HistoricSample: offsets from the message's base and a temperature or an event."""

    x_m: int
    """North offset from the base (m)."""
    y_m: int
    """East offset from the base (m)."""
    z_dm: int
    """-depth (dm)."""
    t_s: int
    """Time offset from ``base_time_s`` (s)."""
    text: str | None = None
    """The HistoricEvent's text; None for a Temperature."""
    value_c: float = 0.0
    """The Temperature's value (fp32)."""


class PacketMessage(NamedTuple):
    """One HistoricData: its base (fp32 radians, fp32 POSIX s) and its samples."""

    base_lat_rad: float
    base_lon_rad: float
    base_time_s: float
    sys_id: int
    samples: tuple[PacketSample, ...]


def packet_size_bytes(message: PacketMessage) -> int:
    """Bytes of the serialised HistoricData (header, fields and footer)."""
    size = HISTORIC_DATA_BYTES
    for s in message.samples:
        size += TEMPERATURE_SAMPLE_BYTES if s.text is None else \
            EVENT_SAMPLE_BYTES + len(s.text.encode("utf-8"))
    return size


class PacketCodec:
    """The sharing wire format as :class:`PacketMessage` objects (see the module docstring).

    ``sys_id`` and ``key`` as for :class:`~auvsampler.imc.peer_codec.HistoricDataCodec`.
    """

    def __init__(self, grid: MissionGrid, sys_id: int, key: bytes | None = None) -> None:
        self.grid = grid
        self.sys_id = int(sys_id)
        self.key = key
        self._layers_z_dm = tuple(_z_dm(d) for d in grid.depths_m)
        self._state_texts: dict[tuple[Any, ...], tuple[str, str]] = {}
        """State texts without and with a position, by (vehicle, destination, acks)."""
        self._base = _base(grid)
        """The grid's message base: fp32 radians and that point on the grid (east, north)."""
        self._z_dm_of: dict[float, int] = {}
        """Depths of states (dm) by depth (m): a vehicle's depth repeats."""
        self._last_base: tuple[float, float] = (math.nan, math.nan)
        """The last state message's base time and its fp32 (a vehicle's next states share
        it: it changes every 1024 s)."""

    def encode(self, status: PeerStatus | None, cells: Sequence[SharedCell]
               ) -> list[PacketMessage]:
        grid = self.grid
        lat_rad, lon_rad, (base_e, base_n) = self._base
        if status is not None and not cells:
            return [self._state_message(status, lat_rad, lon_rad, base_e, base_n)]
        cell_list = checked_cells(grid, cells)
        state_text, state_en, state_depth = ("", (base_e, base_n), 0.0) if status is None \
            else state_item(grid, status)
        state_z = _z_dm(state_depth)
        messages = []
        for group in share_groups(status, cell_list):
            base_t = base_time_s(min(
                status.time_posix_s if it is None else it.time_posix_s  # type: ignore[union-attr]
                for it in group))
            samples = []
            if status is not None and any(it is None for it in group):
                samples.append(PacketSample(
                    _offset_m(state_en[1] - base_n, "north"),
                    _offset_m(state_en[0] - base_e, "east"), state_z,
                    int(round(status.time_posix_s - base_t)), state_text))
            for run in cell_runs(group):
                for k, c in enumerate(run):
                    east, north = grid.cell_east_north_m(*c.cell)
                    x = _offset_m(float(north) - base_n, "north")
                    y = _offset_m(float(east) - base_e, "east")
                    z = self._layers_z_dm[c.layer]
                    t = int(round(c.time_posix_s - base_t))
                    if k == 0:
                        samples.append(PacketSample(x, y, z, t, run_marker(run)))
                    samples.append(PacketSample(x, y, z, t, None, _fp32(float(c.value_c))))
            base_fp32 = _fp32(base_t)
            if self.key is not None:
                samples.append(PacketSample(0, 0, 0, 0, mac_text(
                    self.key, lat_rad, lon_rad, base_fp32,
                    self._mac_items(samples, self.sys_id))))
            messages.append(PacketMessage(lat_rad, lon_rad, base_fp32, self.sys_id,
                                          tuple(samples)))
        return messages

    def _state_message(self, status: PeerStatus, lat_rad: float, lon_rad: float,
                       base_e: float, base_n: float) -> PacketMessage:
        """The one message of a state without cells (what :meth:`encode` makes of it, the
        most frequent message, without grouping)."""
        state_text, state_en, state_depth = self._state_item(status, base_e, base_n)
        t_posix = status.time_posix_s
        base_t = base_time_s(t_posix)
        if base_t == self._last_base[0]:
            base_fp32 = self._last_base[1]
        else:
            base_fp32 = _fp32(base_t)
            self._last_base = (base_t, base_fp32)
        # a state placed on the grid lies within the offsets' range (state_item's test: no
        # more than INT16_MAX m from the base, so its rounding is no further either)
        x, y = round(state_en[1] - base_n), round(state_en[0] - base_e)
        z = self._z_dm_of.get(state_depth)
        if z is None:
            z = _z_dm(state_depth)
            if len(self._z_dm_of) < 4096:
                self._z_dm_of[state_depth] = z
        samples = [PacketSample(x, y, z, int(round(t_posix - base_t)), state_text)]
        if self.key is not None:
            samples.append(PacketSample(0, 0, 0, 0, mac_text(
                self.key, lat_rad, lon_rad, base_fp32, self._mac_items(samples, self.sys_id))))
        return PacketMessage(lat_rad, lon_rad, base_fp32, self.sys_id, tuple(samples))

    def _state_item(self, status: PeerStatus, base_e: float, base_n: float
                    ) -> tuple[str, tuple[float, float], float]:
        """:func:`~auvsampler.imc.peer_codec.state_item` of a state (``base_e``, ``base_n``:
        the grid's base), its text taken from those of this codec's earlier states of the same
        parts (a vehicle's states repeat their text from one message to the next)."""
        try:
            key = (status.vehicle, status.destination, tuple(status.acks.items()))
            texts = self._state_texts.get(key)
        except TypeError:  # a part that cannot be a key (e.g. a list for the destination)
            return state_item(self.grid, status)
        if texts is None:
            item = state_item(self.grid, status)  # checks the names
            if len(self._state_texts) >= 256:
                self._state_texts.clear()
            self._state_texts[key] = (_state_text(status, False), _state_text(status, True))
            return item
        lat, lon = status.lat_deg, status.lon_deg
        if lat is not None and lon is not None:
            e, n = self.grid.latlon_to_east_north_m(lat, lon)
            if not max(abs(float(e) - base_e), abs(float(n) - base_n)) > INT16_MAX:
                return texts[1], (float(e), float(n)), status.depth_m
        return texts[0], (base_e, base_n), 0.0

    @staticmethod
    def _mac_items(samples: Sequence[PacketSample], sys_id: int) -> list[MacItem]:
        return [(sys_id, m.x_m, m.y_m, m.z_dm, m.t_s, m.text,
                 m.value_c if m.text is None else None) for m in samples]

    def size_bytes(self, message: Any) -> int:
        return packet_size_bytes(message)

    def decode(self, message: Any) -> SharePacket:
        """What :func:`~auvsampler.imc.peer_codec.decode_share` reads from the same message."""
        if not isinstance(message, PacketMessage):
            raise ShareFormatError(f"expected PacketMessage, got {type(message).__name__}")
        base_lat, base_lon, base_t, _, samples = message
        if not (math.isfinite(base_lat) and math.isfinite(base_lon) and math.isfinite(base_t)):
            for name in ("base_lat_rad", "base_lon_rad", "base_time_s"):
                if not math.isfinite(getattr(message, name)):
                    raise ShareFormatError(f"PacketMessage.{name} is not finite")
        if self.key is not None:
            check_mac(self.key, message.base_lat_rad, message.base_lon_rad,
                      message.base_time_s, self._mac_items(message.samples, message.sys_id))
        elif len(samples) == 1:
            x, y, z, t, text, _ = samples[0]
            if text is not None and text.startswith(_STATE_PREFIX):
                # a state alone (the most frequent message): what read_share_items reads of it
                lat_rad, lon_rad, own_base = self._base
                base_e, base_n = own_base if base_lat == lat_rad and base_lon == lon_rad else \
                    base_east_north(self.grid, base_lat, base_lon)
                return SharePacket(state_at(self.grid, float(base_e) + y, float(base_n) + x, z,
                                            base_t + t, text))
        return read_share_items(
            self.grid, message.base_lat_rad, message.base_lon_rad, message.base_time_s,
            ((m.x_m, m.y_m, m.z_dm, m.t_s, m.text, m.value_c if m.text is None else None)
             for m in message.samples))
