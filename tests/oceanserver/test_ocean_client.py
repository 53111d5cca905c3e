"""Ocean client: values equal the reader's, reconnection after a restart, clean timeouts."""

from __future__ import annotations

import asyncio
import socket
import time

import numpy as np
import pytest

from auvsampler import default_data_file
from oceanserver.client import OceanClient, OceanServerError, OceanServerUnavailable
from oceanserver.server import ServerThread
from oceanserver.sinmod import SinmodField

T_0130 = 1452735000.0


@pytest.fixture(scope="module")
def field() -> SinmodField:
    return SinmodField.open(default_data_file())


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def test_sample_and_temperature_match_the_reader(field) -> None:
    rng = np.random.default_rng(2)
    n = 25_000  # more than one batch
    lat, lon = field.grid_position_latlon_deg(rng.uniform(-1, 32, n), rng.uniform(-1, 32, n))
    depth = rng.uniform(0, 100, n)
    tt = rng.uniform(field.time_posix_s[0], field.time_posix_s[-1] + 600, n)
    ref = field.sample(["temperature", "v_north"], lat, lon, depth, tt)
    land_lat, land_lon = field.grid_position_latlon_deg(21, 0)

    async def go():
        with ServerThread(field) as srv:
            async with OceanClient(*srv.address) as ocean:
                assert await ocean.listvar() == list(field.variables)
                info = await ocean.info()
                assert info["time_posix_s"] == field.time_posix_s.tolist()
                res = await ocean.sample(["temperature", "v_north"],
                                         {"lat": lat, "lon": lon, "depth": depth, "time": tt})
                t = await ocean.temperature_c(63.47, 7.52, 0.5, T_0130)
                t_land = await ocean.temperature_c(float(land_lat), float(land_lon), 0.5, T_0130)
                with pytest.raises(OceanServerError, match="unknown_variable"):
                    await ocean.sample(["oxygen"], [(63.47, 7.52, 0.5, T_0130)])
                with pytest.raises(OceanServerError, match="bad_point"):
                    await ocean.sample(["temperature"], [(63.47, 7.52, -4.0, T_0130)])
                # the connection survives server-side errors
                assert await ocean.temperature_c(63.47, 7.52, 0.5, T_0130) == t
                return res, t, t_land

    res, t, t_land = asyncio.run(go())
    assert list(res.status) == list(ref.status)
    np.testing.assert_array_equal(res.time_clamped, ref.time_clamped)
    for name in ("temperature", "v_north"):
        np.testing.assert_allclose(res.values[name], ref.values[name], atol=1e-6, equal_nan=True)
    one = field.sample(["temperature"], 63.47, 7.52, 0.5, T_0130).values["temperature"][0]
    assert t == pytest.approx(one, abs=1e-6)
    assert t_land is None


def test_reconnects_after_the_server_restarts_on_the_same_port(field) -> None:
    port = _free_port()

    async def go():
        first = ServerThread(field, port=port)
        first.start()
        ocean = OceanClient("127.0.0.1", port, timeout_s=5.0, backoff_max_s=0.2)
        try:
            before = await ocean.temperature_c(63.47, 7.52, 0.5, T_0130)
            await asyncio.to_thread(first.stop)
            with pytest.raises(OceanServerUnavailable):
                await ocean.sample(["temperature"], [(63.47, 7.52, 0.5, T_0130)], timeout_s=0.5)
            # the server comes back while a request is waiting for it
            second = ServerThread(field, port=port)
            loop = asyncio.get_running_loop()
            loop.call_later(0.4, second.start)
            try:
                after = await ocean.temperature_c(63.47, 7.52, 0.5, T_0130)
            finally:
                await asyncio.to_thread(second.stop)
            return before, after, ocean.reconnects
        finally:
            await ocean.close()

    before, after, reconnects = asyncio.run(go())
    assert before is not None and after == before
    assert reconnects >= 1


def test_times_out_cleanly_when_nobody_listens() -> None:
    port = _free_port()

    async def go():
        ocean = OceanClient("127.0.0.1", port, timeout_s=0.6, backoff_max_s=0.1)
        t0 = time.monotonic()
        with pytest.raises(OceanServerUnavailable, match="unreachable"):
            await ocean.temperature_c(63.47, 7.52, 0.5, T_0130)
        return time.monotonic() - t0

    elapsed = asyncio.run(go())
    assert 0.5 < elapsed < 3.0


def test_times_out_cleanly_when_the_server_never_answers() -> None:
    async def go():
        async def mute(reader, writer):
            await reader.read(1 << 20)
            await asyncio.sleep(30)

        srv = await asyncio.start_server(mute, "127.0.0.1", 0)
        port = srv.sockets[0].getsockname()[1]
        ocean = OceanClient("127.0.0.1", port, timeout_s=0.5)
        t0 = time.monotonic()
        try:
            with pytest.raises(OceanServerUnavailable, match="no answer"):
                await ocean.listvar()
        finally:
            await ocean.close()
            srv.close()
        return time.monotonic() - t0

    elapsed = asyncio.run(go())
    assert 0.4 < elapsed < 3.0


def test_rejects_bad_points_locally() -> None:
    ocean = OceanClient("127.0.0.1", 1)
    with pytest.raises(ValueError, match="not finite"):
        asyncio.run(ocean.sample(["temperature"], [(np.nan, 7.5, 0.5, T_0130)]))
    with pytest.raises(ValueError, match="rows"):
        asyncio.run(ocean.sample(["temperature"], [(63.0, 7.5)]))
