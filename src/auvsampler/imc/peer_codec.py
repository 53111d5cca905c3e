"""What actors tell each other, encoded in IMC: sampled cells and their own state.

Choice of message: IMC's HistoricData family, the messages IMC has for located, timed samples
on thin links (DUNE's DataStore packs its store-and-forward data into it). One transmission is
one ``HistoricData``: ``base_lat``/``base_lon`` are the mission grid's centre (radians) and
``base_time`` a whole multiple of 1024 s of POSIX vehicle time at or before its earliest item
(exact in the message's 32-bit float). Its ``data`` holds ``HistoricSample`` items:

- a cell: ``sys_id`` = IMC id of the actor that sent it (its own cells and those it relays for
  other vehicles; the run marker names each cell's source), ``x``/``y`` = north/east offset
  (m) of the cell centre from the base, ``z`` = -depth of the cell's layer (dm, the sign DUNE's
  DataStore uses; a receiver takes the grid layer nearest it), ``t`` = observation time -
  base_time (s), ``priority`` 0, ``sample`` = ``Temperature`` (the cell mean, degrees C). A cell
  costs 19 bytes on the wire.
- a run marker before each run of one source's cells with consecutive sequence numbers: its
  ``sample`` is a ``HistoricEvent`` with the text ``auvsampler-cells SOURCE FIRST``; the k-th
  cell after it has ``sample_id`` ``SOURCE/(FIRST + k)``. Ids therefore survive the trip
  exactly, and a receiver drops repeats by id (re-sending is harmless). In a mission whose
  observations count with their sample counts (``gp.sample_noise_var_c2``) the marker ends in
  ``n=N1,N2,...``, the number of samples each cell of the run averages.
- the sender's state, located at its vehicle (``x``, ``y``, ``z``, ``t``): a ``HistoricEvent``
  ``auvsampler-state VEHICLE dest=IX,IY ack=SRC:N,...`` (``dest=none`` without a destination,
  ``pos=none`` when the position is unknown). ``ack=SRC:N`` says the sender holds every cell of
  SRC numbered below N, so peers re-send only what is missing.

Why not others: a bare ``Temperature`` has no position; raw samples at 1 Hz cost 26 bytes a
second; one text message per cell costs ~40 bytes; ``DevDataBinary`` would be smaller but is
opaque to Neptus and every other IMC tool, while HistoricData with Temperature samples is
standard and keeps value, place and time readable. The noise variance of a cell is not sent:
peers fly the same mission and compute it from its ``[gp]`` table (and the count, when sent).
"""

from __future__ import annotations

import functools
import math
from collections.abc import Iterable, Sequence
from typing import TYPE_CHECKING, Any

import numpy as np

from auvsampler.agent import PeerStatus, SharedCell, ShareFormatError, SharePacket
from auvsampler.grid import Cell, MissionGrid
from auvsampler.imc.share_mac import MacItem, check_mac, mac_text

if TYPE_CHECKING:  # imcpy is imported where an IMC object is made or read: the fast
    import imcpy  # simulator's codec (share_packets) uses the rest without it (0.2-0.3 s)

CELLS_TAG = "auvsampler-cells"
STATE_TAG = "auvsampler-state"
BASE_TIME_STEP_S = 1024.0
"""base_time is a multiple of this: exactly representable in IMC's fp32 up to year 2106."""
INT16_MAX = 32767
MAX_ITEMS_PER_MESSAGE = 120
"""About 2.4 kB: one UDP datagram, well inside IMC's 64 kB message limit."""


def _check_name(name: str, what: str) -> None:
    if not (_plain_name(name) if len(name) <= 64 else _plain_name.__wrapped__(name)):
        raise ValueError(f"{what} {name!r} must be non-empty without spaces, ',', ':' or '='")


@functools.lru_cache(maxsize=4096)
def _plain_name(name: str) -> bool:
    """Whether a vehicle or source name can go into a message (a fleet's few names, cached)."""
    return bool(name) and not any(c.isspace() for c in name) and not any(c in name for c in ",:=")


def _offset_m(value: float, what: str) -> int:
    v = round(float(value))
    if not -INT16_MAX <= v <= INT16_MAX:
        raise ValueError(f"{what} offset {value:.0f} m does not fit HistoricSample (+-32767 m)")
    return int(v)


def _z_dm(depth_m: float) -> int:
    return int(max(-INT16_MAX, min(INT16_MAX, round(-10.0 * float(depth_m)))))


def base_time_s(first_time_posix_s: float) -> float:
    """The base_time of a message whose earliest item is at ``first_time_posix_s``."""
    return math.floor(first_time_posix_s / BASE_TIME_STEP_S) * BASE_TIME_STEP_S


def _base(grid: MissionGrid) -> tuple[float, float, tuple[float, float]]:
    """The message base of a grid: its centre as fp32 radians, and that point on the grid."""
    return _base_at(grid.centre_lat_deg, grid.centre_lon_deg)


@functools.lru_cache(maxsize=32)
def _base_at(centre_lat_deg: float, centre_lon_deg: float
             ) -> tuple[float, float, tuple[float, float]]:
    lat_rad = float(np.float32(math.radians(centre_lat_deg)))
    lon_rad = float(np.float32(math.radians(centre_lon_deg)))
    # the grid's plane depends on its centre alone
    e, n = MissionGrid(centre_lat_deg, centre_lon_deg, 1, 1, 1.0).latlon_to_east_north_m(
        math.degrees(lat_rad), math.degrees(lon_rad))
    return lat_rad, lon_rad, (float(e), float(n))


class _Builder:
    """Turns one group of items into a HistoricData message."""

    def __init__(self, grid: MissionGrid, sys_id: int) -> None:
        import imcpy

        self.grid = grid
        self.sys_id = sys_id
        self.base_lat_rad, self.base_lon_rad, self.base_en = _base(grid)
        self._msg = imcpy.HistoricData()
        self._base_time = 0.0

    def open(self, first_time_posix_s: float) -> imcpy.HistoricData:
        import imcpy

        msg = imcpy.HistoricData()
        msg.base_lat = self.base_lat_rad
        msg.base_lon = self.base_lon_rad
        self._base_time = base_time_s(first_time_posix_s)
        msg.base_time = self._base_time
        self._msg = msg
        return msg

    def add(self, east_m: float, north_m: float, depth_m: float, time_posix_s: float,
            sample: imcpy.Message) -> None:
        import imcpy

        hs = imcpy.HistoricSample()
        hs.sys_id = self.sys_id
        hs.priority = 0
        hs.x = _offset_m(north_m - self.base_en[1], "north")
        hs.y = _offset_m(east_m - self.base_en[0], "east")
        hs.z = _z_dm(depth_m)
        hs.t = int(round(time_posix_s - self._base_time))
        hs.sample = sample
        self._msg.data.append(hs)


def _event(text: str) -> imcpy.HistoricEvent:
    import imcpy

    ev = imcpy.HistoricEvent()
    ev.type = imcpy.HistoricEvent.EventTypeEnum.INFO
    ev.text = text
    return ev


def _state_text(status: PeerStatus, has_position: bool) -> str:
    for src in status.acks:
        _check_name(src, "source")
    key = (status.vehicle, status.destination, tuple(sorted(status.acks.items())), has_position)
    try:
        return _state_text_of(*key)
    except TypeError:  # a part that cannot be a key (e.g. a list for the destination)
        return _state_text_of.__wrapped__(*key)


@functools.lru_cache(maxsize=1024)
def _state_text_of(vehicle: str, destination: Cell | None, acks: tuple[tuple[str, int], ...],
                   has_position: bool) -> str:
    """A state's text (a vehicle's states repeat their text from one message to the next:
    cached)."""
    dest = "none" if destination is None else f"{int(destination[0])},{int(destination[1])}"
    ack_text = ",".join(f"{src}:{int(n)}" for src, n in acks)
    parts = [STATE_TAG, vehicle, f"dest={dest}", f"ack={ack_text}"]
    if not has_position:
        parts.append("pos=none")
    return " ".join(parts)


def encode_share(grid: MissionGrid, sys_id: int, *, status: PeerStatus | None = None,
                 cells: Iterable[SharedCell] = (), key: bytes | None = None
                 ) -> list[imcpy.HistoricData]:
    """The HistoricData messages carrying a state and/or cells (see the module docstring),
    each ending in a tag of the fleet ``key`` when one is given (:mod:`~auvsampler.imc.
    share_mac`).

    Usually one message results; more when the items span more than ~9 h or number more than
    ``MAX_ITEMS_PER_MESSAGE``. In each, the state comes first, then the cells in
    (source, sequence) order with a marker before each run.
    """
    import imcpy

    b = _Builder(grid, sys_id)
    cell_list = checked_cells(grid, cells)
    state_text, state_en, state_depth = ("", b.base_en, 0.0) if status is None else \
        state_item(grid, status)
    groups = share_groups(status, cell_list)
    messages = []
    for group in groups:
        times = [status.time_posix_s if it is None else it.time_posix_s  # type: ignore[union-attr]
                 for it in group]
        msg = b.open(min(times))
        if any(it is None for it in group):
            assert status is not None
            b.add(*state_en, state_depth, status.time_posix_s, _event(state_text))
        for run in cell_runs(group):
            for k, c in enumerate(run):
                east, north = grid.cell_east_north_m(*c.cell)
                depth_m = grid.depths_m[c.layer]
                if k == 0:
                    b.add(float(east), float(north), depth_m, c.time_posix_s,
                          _event(run_marker(run)))
                temp = imcpy.Temperature()
                temp.value = float(c.value_c)
                b.add(float(east), float(north), depth_m, c.time_posix_s, temp)
        if key is not None:
            tag = imcpy.HistoricSample()
            tag.sys_id = sys_id
            tag.sample = _event(mac_text(key, msg.base_lat, msg.base_lon, msg.base_time,
                                         _mac_items(msg)))
            msg.data.append(tag)
        messages.append(msg)
    return messages


def _mac_items(msg: imcpy.HistoricData) -> list[MacItem]:
    import imcpy

    out: list[MacItem] = []
    for hs in msg.data:
        if not isinstance(hs, imcpy.HistoricSample):
            out.append((0, 0, 0, 0, 0, None, None))
            continue
        sample = hs.sample
        text = sample.text if isinstance(sample, imcpy.HistoricEvent) else None
        value = float(sample.value) if isinstance(sample, imcpy.Temperature) else None
        out.append((hs.sys_id, hs.x, hs.y, hs.z, hs.t, text, value))
    return out


def cell_runs(items: Iterable[SharedCell | None]) -> list[list[SharedCell]]:
    """The cells of ``items`` (None, a state, left out) in (source, sequence) order, in runs of
    one source's consecutive sequence numbers: each run follows one marker."""
    runs: list[list[SharedCell]] = []
    for c in sorted((it for it in items if it is not None),
                    key=lambda c: (c.source, c.sequence)):
        last = runs[-1][-1] if runs else None
        if last is not None and last.source == c.source and c.sequence == last.sequence + 1:
            runs[-1].append(c)
        else:
            runs.append([c])
    return runs


def run_marker(run: Sequence[SharedCell]) -> str:
    """The marker text before a run: its source and first sequence number, then
    ``n=N1,N2,...`` (each cell's sample count) when the cells carry their counts."""
    first = run[0]
    text = f"{CELLS_TAG} {first.source} {int(first.sequence)}"
    if any(c.n_samples for c in run):
        text += " n=" + ",".join(str(int(c.n_samples)) for c in run)
    return text


def _run_counts(text: str, parts: list[str]) -> list[int] | None:
    """The sample counts of a marker's ``n=`` field (None without one)."""
    if len(parts) == 3:
        return None
    counts = parts[3][2:].split(",") if len(parts) == 4 and parts[3].startswith("n=") else []
    if not counts or not all(n.isdigit() for n in counts):
        raise ShareFormatError(f"cell run marker {text!r} is malformed")
    return [int(n) for n in counts]


def checked_cells(grid: MissionGrid, cells: Iterable[SharedCell]) -> list[SharedCell]:
    """The cells as a list; ValueError for one that cannot be sent."""
    cell_list = list(cells)
    for c in cell_list:
        _check_name(c.source, "source")
        if not grid.contains(c.cell):
            raise ValueError(f"cell {list(c.cell)} of {c.sample_id} is outside the grid")
        grid.check_layers(c.layer)
        if not (math.isfinite(c.value_c) and math.isfinite(c.time_posix_s)):
            raise ValueError(f"cell {c.sample_id} has no finite value or time")
    return cell_list


def state_item(grid: MissionGrid, status: PeerStatus
               ) -> tuple[str, tuple[float, float], float]:
    """The state's text and where it is placed: (east, north) on the grid (m) and depth (m).

    A state without a position, or one too far from the base for HistoricSample, is placed at
    the base with ``pos=none``.
    """
    _check_name(status.vehicle, "vehicle")
    base_en = _base(grid)[2]
    state_en, state_depth = base_en, 0.0
    has_position = status.lat_deg is not None and status.lon_deg is not None
    if has_position:
        e, n = grid.latlon_to_east_north_m(status.lat_deg, status.lon_deg)
        if max(abs(float(e) - base_en[0]), abs(float(n) - base_en[1])) > INT16_MAX:
            has_position = False
        else:
            state_en, state_depth = (float(e), float(n)), status.depth_m
    return _state_text(status, has_position), state_en, state_depth


def share_groups(status: PeerStatus | None, cells: Sequence[SharedCell]
                 ) -> list[list[SharedCell | None]]:
    """The items of each message (None stands for the state), grouped in time order so that
    every time offset fits its message's base and no message holds too many items."""
    items: list[tuple[float, int, SharedCell | None]] = [
        (c.time_posix_s, k, c) for k, c in enumerate(cells)]
    if status is not None:
        items.append((status.time_posix_s, -1, None))
    items.sort(key=lambda it: (it[0], it[1]))
    groups: list[list[SharedCell | None]] = []
    group_start = 0.0
    for when, _, item in items:
        base = base_time_s(group_start)
        if (not groups or len(groups[-1]) >= MAX_ITEMS_PER_MESSAGE // 2
                or round(when - base) > INT16_MAX):
            groups.append([])
            group_start = when
        groups[-1].append(item)
    return groups


def _parse_state(text: str, time_posix_s: float, lat: float, lon: float, depth_m: float
                 ) -> PeerStatus:
    fields = _state_fields if len(text) <= _CACHED_TEXT_CHARS else _state_fields.__wrapped__
    vehicle, destination, ack_items, has_position = fields(text)
    acks = dict(ack_items)
    if not has_position:
        return PeerStatus(vehicle, time_posix_s, destination=destination, acks=acks)
    return PeerStatus(vehicle, time_posix_s, lat, lon, depth_m, destination, acks)


_CACHED_TEXT_CHARS = 512
"""State texts up to this long are cached once read (a fleet's; a longer one is read anew)."""


@functools.lru_cache(maxsize=1024)
def _state_fields(text: str) -> tuple[str, Cell | None, tuple[tuple[str, int], ...], bool]:
    """A state text's vehicle, destination, acknowledgements and whether it has a position
    (a vehicle's state texts repeat from one message to the next: cached)."""
    tokens = text.split()
    if len(tokens) < 2:
        raise ShareFormatError(f"state text {text!r} names no vehicle")
    vehicle = tokens[1]
    destination: Cell | None = None
    acks: dict[str, int] = {}
    has_position = True
    for token in tokens[2:]:
        key, sep, value = token.partition("=")
        if not sep:
            raise ShareFormatError(f"state item {token!r} is not KEY=VALUE")
        try:
            if key == "dest" and value != "none":
                ix, iy = value.split(",")
                destination = (int(ix), int(iy))
            elif key == "ack" and value:
                for item in value.split(","):
                    src, _, n = item.rpartition(":")
                    if not src or int(n) < 0:
                        raise ValueError(item)
                    acks[src] = int(n)
            elif key == "pos" and value == "none":
                has_position = False
        except ValueError:
            raise ShareFormatError(f"state item {token!r} is malformed") from None
    return vehicle, destination, tuple(acks.items()), has_position


def decode_share(msg: imcpy.HistoricData, grid: MissionGrid, key: bytes | None = None
                 ) -> SharePacket:
    """Read a HistoricData written by :func:`encode_share` (items of other kinds, and cells
    outside the grid or at a depth on none of its layers, are skipped).

    Raises :class:`ShareFormatError` naming the problem for a malformed auvsampler item, and
    with a fleet ``key`` :class:`~auvsampler.imc.share_mac.ShareAuthError` for a message
    without a valid tag.
    """
    import imcpy

    if not isinstance(msg, imcpy.HistoricData):
        raise ShareFormatError(f"expected HistoricData, got {type(msg).__name__}")
    for name in ("base_lat", "base_lon", "base_time"):
        if not math.isfinite(getattr(msg, name)):
            raise ShareFormatError(f"HistoricData.{name} is not finite")
    if key is not None:
        check_mac(key, msg.base_lat, msg.base_lon, msg.base_time, _mac_items(msg))
    return read_share_items(grid, msg.base_lat, msg.base_lon, float(msg.base_time),
                            (_share_item(hs) for hs in msg.data))


ShareItem = tuple[float, float, float, float, "str | None", "float | None"]
"""One item of a sharing message: north and east offsets from the base (m), z (dm, minus the
depth), seconds after the base time, and an event's text or a temperature (C)."""


def _share_item(item: Any) -> ShareItem | None:
    import imcpy

    if not isinstance(item, imcpy.HistoricSample):
        return None
    sample = item.sample
    if isinstance(sample, imcpy.HistoricEvent):
        return (item.x, item.y, item.z, item.t, sample.text, None)
    if isinstance(sample, imcpy.Temperature):
        return (item.x, item.y, item.z, item.t, None, float(sample.value))
    return None


def read_share_items(grid: MissionGrid, base_lat_rad: float, base_lon_rad: float,
                     base_time_s: float, items: Iterable[ShareItem | None]) -> SharePacket:
    """The content of a sharing message's items (None: an item of another kind, skipped)."""
    base_e, base_n = base_east_north(grid, base_lat_rad, base_lon_rad)
    packet = SharePacket()
    run: tuple[str, int] | None = None
    counts: list[int] | None = None  # the run's sample counts, when its marker has them
    used = 0  # cells of the run read
    for item in items:
        if item is None:
            packet.skipped += 1
            continue
        x, y, z, t, text, value = item
        east, north, when = float(base_e) + y, float(base_n) + x, base_time_s + t
        if text is not None:
            _check_counted(counts, used)
            counts, used = None, 0
            if text.startswith(CELLS_TAG + " "):
                parts = text.split()
                if len(parts) not in (3, 4) or not parts[2].isdigit():
                    raise ShareFormatError(f"cell run marker {text!r} is malformed")
                run = (parts[1], int(parts[2]))
                counts = _run_counts(text, parts)
            elif text.startswith(STATE_TAG + " "):
                packet.status = state_at(grid, east, north, z, when, text)
                run = None
            else:
                packet.skipped += 1
                run = None
            continue
        if run is None or value is None:
            packet.skipped += 1
            continue
        source, seq = run
        run = (source, seq + 1)
        used += 1
        if counts is not None and used > len(counts):
            raise ShareFormatError(f"the run of {source} from {seq - used + 1} has more cells "
                                   f"than its {len(counts)} sample counts")
        n_samples = counts[used - 1] if counts is not None else 0
        ix, iy = grid.cell_of_east_north(east, north)
        cell = (int(ix), int(iy))
        reason = ("outside_grid" if not grid.contains(cell)
                  else "not_finite" if not math.isfinite(value) else None)
        layer = 0
        if reason is None:
            try:
                layer = grid.layer_of_depth(-z / 10.0)
            except ValueError:
                reason = "unknown_layer"
        if reason is not None:
            packet.skipped += 1
            packet.rejected[reason] += 1
            continue
        packet.cells.append(SharedCell(source, seq, cell, value, when, layer, n_samples))
    _check_counted(counts, used)
    return packet


def _check_counted(counts: list[int] | None, used: int) -> None:
    """ShareFormatError when a run ended before the cells its marker counted."""
    if counts is not None and used != len(counts):
        raise ShareFormatError(f"a run marker counts {len(counts)} cells, the run has {used}")


def base_east_north(grid: MissionGrid, base_lat_rad: float, base_lon_rad: float
                    ) -> tuple[float, float]:
    """Where a message's base lies on the grid (east, north; m)."""
    lat_rad, lon_rad, own_base = _base(grid)
    if base_lat_rad == lat_rad and base_lon_rad == lon_rad:
        base_e, base_n = own_base
    else:
        base_e, base_n = grid.latlon_to_east_north_m(math.degrees(base_lat_rad),
                                                     math.degrees(base_lon_rad))
    return base_e, base_n


def state_at(grid: MissionGrid, east_m: float, north_m: float, z_dm: float,
             time_posix_s: float, text: str) -> PeerStatus:
    """The state a state item's text says, at the item's place on the grid and time."""
    lat, lon = grid.east_north_m_to_latlon(east_m, north_m)
    return _parse_state(text, time_posix_s, float(lat), float(lon), -z_dm / 10.0)


def message_size_bytes(msg: imcpy.Message) -> int:
    """Size of a message on the wire (header, fields and footer)."""
    import imcpy

    return len(imcpy.Packet.serialize(msg))


class HistoricDataCodec:
    """The sharing wire format of one mission's vehicle: HistoricData (see the module docstring).

    ``sys_id`` is the IMC id stamped on every cell the sender sends (its own and relayed ones);
    each cell carries the depth of its layer. With a fleet ``key`` messages are tagged and
    checked (:mod:`~auvsampler.imc.share_mac`). The actor sends these; the fast simulator carries
    the same messages as light objects (:class:`~auvsampler.imc.share_packets.PacketCodec`), so
    its link studies count the bytes the actor sends.
    """

    def __init__(self, grid: MissionGrid, sys_id: int, key: bytes | None = None) -> None:
        self.grid = grid
        self.sys_id = int(sys_id)
        self.key = key
        """The fleet key: every message is tagged and every one received must be."""

    def encode(self, status: PeerStatus | None, cells: Sequence[SharedCell]
               ) -> list[imcpy.HistoricData]:
        return encode_share(self.grid, self.sys_id, status=status, cells=cells, key=self.key)

    def size_bytes(self, message: Any) -> int:
        return message_size_bytes(message)

    def decode(self, message: Any) -> SharePacket:
        return decode_share(message, self.grid, self.key)
