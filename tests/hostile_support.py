"""A hostile or broken sender on the vehicle network: it announces itself as a peer's actor and
sends what it likes to an actor's IMC port (tests and benchmarks of the actor's input checks)."""

from __future__ import annotations

import math
import socket
import time
from collections.abc import Iterator

import imcpy
import numpy as np

from auvsampler.actor.settings import actor_system_name
from auvsampler.agent.peer_exchange import PeerStatus, SharedCell
from auvsampler.grid import MissionGrid
from auvsampler.imc.peer_codec import encode_share

SPOOF_IMC_ID = 0x4D02


class Spoofer:
    """A UDP socket that claims to be ``vehicle``'s actor towards one actor."""

    def __init__(self, vehicle: str, imc_id: int = SPOOF_IMC_ID) -> None:
        self.vehicle = vehicle
        self.imc_id = imc_id
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1", 0))
        self.sock.setblocking(False)
        self.port = self.sock.getsockname()[1]
        self.sent = 0

    def close(self) -> None:
        self.sock.close()

    def stamp(self, msg: imcpy.Message) -> bytes:
        msg.src = self.imc_id
        msg.src_ent = 0xFF
        msg.dst = 0xFFFF
        msg.dst_ent = 0xFF
        msg.timestamp = time.time()
        return imcpy.Packet.serialize(msg)

    def announce(self, ports: list[int]) -> None:
        a = imcpy.Announce()
        a.sys_name = actor_system_name(self.vehicle)
        a.sys_type = imcpy.SystemType.CCU
        a.services = f"imc+udp://127.0.0.1:{self.port}/"
        data = self.stamp(a)
        for p in ports:
            self.send_bytes(data, p)

    def send_bytes(self, data: bytes, port: int) -> None:
        try:
            self.sock.sendto(data, ("127.0.0.1", port))
            self.sent += 1
        except (BlockingIOError, OSError):
            pass  # a full socket buffer drops the datagram, as the network would

    def send(self, msg: imcpy.Message, port: int) -> None:
        self.send_bytes(self.stamp(msg), port)


def cells_message(grid: MissionGrid, source: str, first_seq: int, values: list[float],
                  time_posix_s: float, cells: list[tuple[int, int]] | None = None,
                  status: PeerStatus | None = None, north_offset_m: int = 0
                  ) -> imcpy.HistoricData:
    """HistoricData of ``source``'s cells ``first_seq ...`` with ``values`` (any float: NaN,
    1e6), at sea cells of ``grid`` unless ``cells`` are given, moved ``north_offset_m`` (off
    the grid if need be)."""
    sea = [tuple(int(v) for v in c) for c in np.argwhere(~grid.land)]
    where = cells or [sea[(first_seq + k) * 7 % len(sea)] for k in range(len(values))]
    shared = [SharedCell(source, first_seq + k, where[k], 7.5, time_posix_s)
              for k in range(len(values))]
    msgs = encode_share(grid, SPOOF_IMC_ID, status=status, cells=shared)
    temps = iter(values)
    for msg in msgs:
        for item in msg.data:
            if isinstance(item.sample, imcpy.Temperature):
                item.sample.value = float(next(temps))
                item.x = int(max(-32767, min(32767, item.x + north_offset_m)))
    return msgs[0]


def poison(grid: MissionGrid, source: str, n: int, time_posix_s: float
           ) -> Iterator[imcpy.HistoricData]:
    """The issue's attack: ``n`` cells of temperatures 1e6, -1e6 and NaN, 60 a message."""
    pattern = [1e6, -1e6, math.nan]
    for first in range(0, n, 60):
        values = [pattern[k % 3] for k in range(first, min(n, first + 60))]
        yield cells_message(grid, source, first, values, time_posix_s)
