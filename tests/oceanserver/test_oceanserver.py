"""Ocean server: both protocols against a live server, fuzzing, concurrency, the command line."""

from __future__ import annotations

import json
import os
import random
import socket
import subprocess
import sys
import threading
import time

import numpy as np
import pytest

from auvsampler import default_data_file
from oceanserver import open_field
from oceanserver.displaced import DisplacedField
from oceanserver.protocol import iso_time
from oceanserver.server import ServerThread
from oceanserver.sinmod import SinmodField

MAX_LINE = 64 * 1024


@pytest.fixture(scope="module")
def field() -> SinmodField:
    return SinmodField.open(default_data_file())


@pytest.fixture(scope="module")
def server(field):
    with ServerThread(field, port=0, max_line_bytes=MAX_LINE) as srv:
        yield srv


class Conn:
    """A blocking line client."""

    def __init__(self, address, timeout: float = 10.0):
        self.sock = socket.create_connection(address, timeout=timeout)
        self.file = self.sock.makefile("rb")

    def ask(self, line: bytes) -> bytes:
        self.sock.sendall(line + b"\n")
        reply = self.file.readline()
        assert reply.endswith(b"\n"), f"no reply line to {line[:80]!r}"
        return reply[:-1]

    def ask_json(self, obj) -> dict:
        return json.loads(self.ask(json.dumps(obj).encode()))

    def close(self) -> None:
        self.file.close()
        self.sock.close()


@pytest.fixture
def conn(server):
    c = Conn(server.address)
    yield c
    c.close()


def _points(field, n, seed):
    rng = np.random.default_rng(seed)
    lat, lon = field.grid_position_latlon_deg(rng.uniform(-2, 33, n), rng.uniform(-2, 33, n))
    depth = rng.uniform(0, 150, n)
    tt = rng.uniform(field.time_posix_s[0] - 1800, field.time_posix_s[-1] + 1800, n)
    return lat, lon, depth, tt


def test_line_protocol_values_and_reasons(field, conn) -> None:
    assert conn.ask(b"listvar") == b"temperature,salinity,u_east,v_north,elevation"
    t = 1452735000.0  # 2016-01-14 01:30 UTC
    lat, lon = field.centre_latlon_deg()
    ref = field.sample(["temperature", "salinity"], 63.47, 7.52, 0.5, t)
    reply = conn.ask(b"temperature,salinity lat=63.47 lon=7.52 date=20160114 time=0130 depth=0.5")
    expect = f"{ref.values['temperature'][0]:.4f},{ref.values['salinity'][0]:.4f}"
    assert reply.decode() == expect
    # CRLF, key order, seconds, default depth 0 (= first layer's value)
    reply = conn.ask(b"salinity time=013000 depth=0 date=20160114 lon=7.52 lat=63.47\r")
    assert reply.decode() == f"{ref.values['salinity'][0]:.4f}"
    assert conn.ask(b"temperature lat=63.47 lon=7.52 date=20160114 time=0130 depth=900") == (
        b"error: below bottom")
    assert conn.ask(b"temperature lat=60.0 lon=7.52 date=20160114 time=0130") == (
        b"error: outside domain")
    li, lo = field.grid_position_latlon_deg(21, 0)  # a land node
    assert conn.ask(f"temperature lat={float(li)} lon={float(lo)} date=20160114 time=0000"
                    .encode()) == b"error: land"


def test_line_protocol_flags_a_clamped_time(field, conn) -> None:
    last = field.time_posix_s[-1]  # 2016-01-14 02:00 UTC, the last step
    ref = field.sample(["temperature"], 63.47, 7.52, 0.5, float(last))
    reply = conn.ask(b"temperature lat=63.47 lon=7.52 date=20160115 time=0000 depth=0.5")
    assert reply.decode() == (f"{ref.values['temperature'][0]:.4f} "
                              "time_clamped=2016-01-14T02:00:00Z")
    inside = conn.ask(b"temperature lat=63.47 lon=7.52 date=20160114 time=0100 depth=0.5")
    assert b"clamped" not in inside


def test_every_line_gets_a_reply_even_a_blank_one(conn) -> None:
    assert conn.ask(b"").startswith(b"error: empty request")
    assert conn.ask(b"  \r").startswith(b"error: empty request")
    assert conn.ask(b"listvar").startswith(b"temperature")  # still in step


@pytest.mark.parametrize("line,fragment", [
    (b"temprature lat=63.47 lon=7.52 date=20160114 time=0130", b"unknown variable"),
    (b"temperature lat=63.47 date=20160114 time=0130", b"missing lon"),
    (b"temperature lat=abc lon=7.52 date=20160114 time=0130", b"not a number"),
    (b"temperature lat=nan lon=7.52 date=20160114 time=0130", b"not finite"),
    (b"temperature lat=63.47 lon=7.52 date=20161314 time=0130", b"month"),
    (b"temperature lat=63.47 lon=7.52 date=2016011 time=0130", b"YYYYMMDD"),
    (b"temperature lat=63.47 lon=7.52 date=20160114 time=0161", b"minute"),
    (b"temperature lat=63.47 lon=7.52 date=20160114 time=0130 depth=-3", b"positive down"),
    (b"temperature lat=99 lon=7.52 date=20160114 time=0130", b"latitude"),
    (b"temperature lat=63.47 lat=63.47 lon=7.52 date=20160114 time=0130", b"twice"),
    (b"temperature lat=63.47 lon=7.52 date=20160114 time=0130 colour=red", b"unknown key"),
    (b",, lat=1", b"variable list"),
    (b"\xc3\xa9t\xc3\xa9", b"not ASCII"),
])
def test_line_protocol_errors(conn, line, fragment) -> None:
    reply = conn.ask(line)
    assert reply.startswith(b"error: ") and fragment in reply, reply


def test_json_protocol_matches_reader(field, conn) -> None:
    lat, lon, depth, tt = _points(field, 500, 1)
    pts = [{"lat": float(a), "lon": float(b), "depth": float(c),
            "time": iso_time(t) if k % 2 else float(t)}
           for k, (a, b, c, t) in enumerate(zip(lat, lon, depth, tt, strict=True))]
    reply = conn.ask_json({"id": "abc", "vars": ["temperature", "u_east"], "points": pts})
    assert reply["id"] == "abc"
    times = [p["time"] if isinstance(p["time"], float) else t for p, t in zip(pts, tt,
                                                                              strict=True)]
    ref = field.sample(["temperature", "u_east"], lat, lon, depth, times)
    assert reply["status"] == list(ref.status)
    assert reply["time_clamped"] == ref.time_clamped.tolist()
    for name in ("temperature", "u_east"):
        got = np.array([np.nan if v is None else v for v in reply["values"][name]])
        np.testing.assert_allclose(got, ref.values[name], atol=1e-6, equal_nan=True)
    assert set(reply["status"]) >= {None, "outside domain", "below bottom"}


def test_json_ops_and_errors(field, conn) -> None:
    r = conn.ask_json({"id": 7, "op": "listvar"})
    assert r["id"] == 7 and r["vars"] == list(field.variables) and r["units"]["temperature"] == (
        "degC")
    r = conn.ask_json({"id": 8, "op": "info"})
    assert r["times"][0] == "2016-01-14T00:00:00Z" and len(r["time_posix_s"]) == 3
    good = {"lat": 63.47, "lon": 7.52, "depth": 1, "time": "2016-01-14T01:00:00+00:00"}
    cases = [
        ({"id": 1, "op": "dance"}, "unknown_op"),
        ({"id": 2, "vars": ["nope"], "points": [good]}, "unknown_variable"),
        ({"id": 3, "vars": "temperature", "points": [good]}, "bad_request"),
        ({"id": 4, "vars": ["temperature"]}, "bad_request"),
        ({"id": 5, "vars": ["temperature"], "points": []}, "bad_request"),
        ({"id": 6, "vars": ["temperature"], "points": [{"lat": 63.47}]}, "bad_request"),
        ({"id": 7, "vars": ["temperature"], "points": [{**good, "lat": "x"}]}, "bad_request"),
        ({"id": 8, "vars": ["temperature"], "points": [{**good, "lat": True}]}, "bad_request"),
        ({"id": 9, "vars": ["temperature"], "points": [{**good, "time": "yesterday"}]},
         "bad_point"),
        ({"id": 10, "vars": ["temperature"], "points": [{**good, "depth": -1}]}, "bad_point"),
        ({"id": 11, "vars": ["temperature"], "points": [good, {**good, "lat": 1e300}]},
         "bad_point"),
        ({"id": 12, "vars": ["temperature"], "points": [3]}, "bad_request"),
    ]
    for req, code in cases:
        r = conn.ask_json(req)
        assert r["id"] == req["id"] and r["error"]["code"] == code, (req, r)
        assert r["error"]["message"]
    r = json.loads(conn.ask(b'{"id": 13, "vars": ["temperature"], "points": [{"lat": NaN, '
                            b'"lon": 7.5, "time": 0}]}'))
    assert r["id"] == 13 and r["error"]["code"] == "bad_point"
    r = json.loads(conn.ask(b'{"id": 14, "vars": '))
    assert r["id"] is None and r["error"]["code"] == "parse_error"
    r = json.loads(conn.ask(b'{"id": \xff}'))
    assert r["error"]["code"] == "parse_error" and "UTF-8" in r["error"]["message"]


def test_oversized_line_is_skipped(conn) -> None:
    huge = b'{"id": 1, "vars": ["temperature"], "points": [' + b" " * (3 * MAX_LINE) + b"]}"
    r = json.loads(conn.ask(huge))
    assert r["error"]["code"] == "line_too_long"
    assert conn.ask(b"x" * (MAX_LINE + 10)).startswith(b"error: request line longer")
    assert conn.ask(b"listvar").startswith(b"temperature")


def _mutations(rng: random.Random, n: int) -> list[bytes]:
    valid = [
        b"temperature,salinity lat=63.47 lon=7.52 date=20160114 time=0130 depth=0.5",
        b'{"id": 1, "vars": ["temperature"], "points": [{"lat": 63.47, "lon": 7.52, '
        b'"depth": 0.5, "time": "2016-01-14T01:30:00Z"}]}',
        b'{"id": 2, "op": "listvar"}',
    ]
    tokens = [b"NaN", b"Infinity", b"-1e400", b"1e308", b"null", b"[]", b"{}", b'"x"', b"-0",
              b"\x00", b"\xff\xfe", b"\\u0000", b"\xed\xa0\x80", b"true", b"9" * 5000]
    out: list[bytes] = []
    while len(out) < n:
        kind = rng.randrange(8)
        if kind == 0:
            line = bytes(rng.randrange(256) for _ in range(rng.randrange(1, 200)))
        elif kind == 1:
            base = bytearray(rng.choice(valid))
            for _ in range(rng.randrange(1, 6)):
                base[rng.randrange(len(base))] = rng.randrange(256)
            line = bytes(base)
        elif kind == 2:
            base = rng.choice(valid)
            line = base[: rng.randrange(1, len(base))]
        elif kind == 3:
            base = rng.choice(valid)
            cut = rng.randrange(len(base))
            line = base[:cut] + rng.choice(tokens) + base[cut + rng.randrange(0, 8):]
        elif kind == 4:
            depth = rng.randrange(1, 200_000)
            line = b'{"id": 3, "vars": ' + b"[" * depth + b"]" * rng.choice([0, depth])
        elif kind == 5:
            line = b"{" * rng.randrange(1, 50_000)
        elif kind == 6:
            line = rng.choice(valid).replace(b"63.47", rng.choice(tokens))
        else:
            line = rng.choice([b"{", b"listvar extra", b"\t{ }", b"temperature", b"=", b"{\"id\":"])
        line = line.replace(b"\n", b"\\")
        if not line.strip():
            line = b"?" + line
        out.append(line)
    return out


def test_fuzz_never_breaks_the_server(field, server) -> None:
    rng = random.Random(20160114)
    lines = _mutations(rng, 1200)
    lines += [b"A" * (MAX_LINE * 2), b"{" + b"9" * (MAX_LINE + 5)]
    c = Conn(server.address)
    try:
        for line in lines:
            reply = c.ask(line)
            if line.lstrip()[:1] == b"{":
                obj = json.loads(reply)
                assert "error" in obj or "values" in obj or "vars" in obj
            else:
                assert reply.startswith(b"error: ") or reply and all(
                    part.replace(b".", b"").replace(b"-", b"").isdigit() or b"_" in part
                    or part.isalpha() for part in reply.split(b",")), reply
        # the same connection still answers correctly
        ref = field.sample(["temperature"], 63.47, 7.52, 0.5, 1452735000.0)
        good = b"temperature lat=63.47 lon=7.52 date=20160114 time=0130 depth=0.5"
        assert c.ask(good).decode() == f"{ref.values['temperature'][0]:.4f}"
    finally:
        c.close()
    c2 = Conn(server.address)
    try:
        assert c2.ask(good).decode() == f"{ref.values['temperature'][0]:.4f}"
    finally:
        c2.close()


def test_clients_vanishing_mid_request(field, server) -> None:
    for payload in (b'{"id": 1, "vars": ["temperature"], "points": [', b"temperature lat=6"):
        s = socket.create_connection(server.address)
        s.sendall(payload)
        s.close()
    # a large request whose sender leaves without reading the answer
    lat, lon, depth, tt = _points(field, 2000, 3)
    pts = [{"lat": float(a), "lon": float(b), "depth": float(c), "time": float(t)}
           for a, b, c, t in zip(lat, lon, depth, tt, strict=True)]
    s = socket.create_connection(server.address)
    s.sendall(json.dumps({"id": 1, "vars": ["temperature"], "points": pts}).encode() + b"\n")
    s.setsockopt(socket.SOL_SOCKET, socket.SO_LINGER, b"\x01\x00\x00\x00\x00\x00\x00\x00")
    s.close()
    c = Conn(server.address)
    try:
        assert c.ask(b"listvar").startswith(b"temperature")
    finally:
        c.close()


def test_unframed_request_of_the_seed_lineage(server) -> None:
    s = socket.create_connection(server.address, timeout=5)
    try:
        s.sendall(b"listvar")
        assert s.recv(1024) == b"temperature,salinity,u_east,v_north,elevation\n"
    finally:
        s.close()


def test_twenty_concurrent_clients_agree_with_the_reader(field, server) -> None:
    errors: list[str] = []

    def client(k: int) -> None:
        try:
            c = Conn(server.address)
            lat, lon, depth, tt = _points(field, 40, 100 + k)
            ref = field.sample(["temperature", "salinity"], lat, lon, depth, tt)
            for j in range(40):
                if j % 2:
                    r = c.ask_json({"id": j, "vars": ["temperature", "salinity"], "points": [
                        {"lat": float(lat[j]), "lon": float(lon[j]), "depth": float(depth[j]),
                         "time": float(tt[j])}]})
                    assert r["id"] == j and r["status"] == [ref.status[j]]
                    for name in ("temperature", "salinity"):
                        v = r["values"][name][0]
                        x = ref.values[name][j]
                        assert (v is None and np.isnan(x)) or abs(v - x) < 1e-6
                else:
                    stamp = time.strftime("%Y%m%d %H%M", time.gmtime(60 * round(tt[j] / 60)))
                    date, hhmm = stamp.split()
                    t_min = 60 * round(tt[j] / 60)
                    one = field.sample(["temperature", "salinity"], lat[j], lon[j], depth[j],
                                       t_min)
                    line = (f"temperature,salinity lat={float(lat[j])!r} lon={float(lon[j])!r} "
                            f"date={date} time={hhmm} depth={float(depth[j])!r}").encode()
                    reply = c.ask(line).decode()
                    if one.status[0] is None:
                        exp = ",".join(f"{one.values[n][0]:.4f}" for n in ("temperature",
                                                                             "salinity"))
                        values, _, flag = reply.partition(" ")
                        assert values == exp
                        assert flag.startswith("time_clamped=") == bool(one.time_clamped[0])
                    else:
                        assert reply == f"error: {one.status[0]}"
            c.close()
        except Exception as exc:  # collected for the main thread
            errors.append(f"client {k}: {exc!r}")

    threads = [threading.Thread(target=client, args=(k,)) for k in range(20)]
    for t in threads:
        t.start()
    for t in threads:
        t.join(60)
    assert not errors, errors


def _spawn(*args: str) -> subprocess.Popen:
    env = dict(os.environ, PYTHONUNBUFFERED="1")
    return subprocess.Popen([sys.executable, "-m", "oceanserver", *args], env=env,
                            stderr=subprocess.PIPE, stdout=subprocess.DEVNULL, text=True)


def _listening_port(proc: subprocess.Popen) -> int:
    """The port a server started with ``--port 0`` says it listens on."""
    deadline = time.monotonic() + 30
    while time.monotonic() < deadline:
        line = proc.stderr.readline()
        if "listening on" in line:
            return int(line.rsplit(":", 1)[1])
    raise AssertionError("no 'listening on' line")


def test_command_line_port_zero_port_taken_and_bad_file(tmp_path) -> None:
    proc = _spawn("--port", "0")
    try:
        port = _listening_port(proc)
        c = Conn(("127.0.0.1", port))
        assert c.ask(b"listvar").startswith(b"temperature")
        c.close()
        taken = subprocess.run([sys.executable, "-m", "oceanserver", "--port", str(port)],
                               capture_output=True, text=True, timeout=60)
        assert taken.returncode == 1 and "already in use" in taken.stderr
    finally:
        proc.terminate()
        proc.wait(timeout=10)
    assert proc.returncode == 0
    bad = tmp_path / "bad.nc"
    bad.write_text("nope")
    res = subprocess.run([sys.executable, "-m", "oceanserver", "--data", str(bad), "--port", "0"],
                         capture_output=True, text=True, timeout=60)
    assert res.returncode == 2 and "bad.nc" in res.stderr
    assert res.stderr.startswith("python -m oceanserver: error: ") and res.stderr.count("\n") == 1


def _served_temperature(options: tuple[str, ...], lat: float, lon: float, t: float
                        ) -> dict[str, list[float]]:
    """The values a server started with ``options`` answers for the temperature at 0.5 m."""
    proc = _spawn("--port", "0", *options)
    try:
        c = Conn(("127.0.0.1", _listening_port(proc)))
        reply = c.ask_json({"vars": ["temperature"], "points": [
            {"lat": lat, "lon": lon, "depth": 0.5, "time": t}]})["values"]
        c.close()
    finally:
        proc.terminate()
        proc.wait(timeout=10)
    return reply


def test_command_line_serves_the_water_displaced(field) -> None:
    """``--displace-m EAST NORTH``: the server answers the file's water moved, as a mission's
    ``[truth] displace_m`` samples it."""
    lat, lon, t = 63.47, 7.52, float(field.time_posix_s[1])
    reply = _served_temperature(("--displace-m", "2000", "-1000"), lat, lon, t)
    moved = DisplacedField(field, 2000.0, -1000.0).sample(["temperature"], lat, lon, 0.5, t)
    assert reply["temperature"][0] == pytest.approx(float(moved.values["temperature"][0]))
    same = field.sample(["temperature"], lat, lon, 0.5, t).values["temperature"][0]
    assert abs(reply["temperature"][0] - same) > 1e-4
    bad = subprocess.run([sys.executable, "-m", "oceanserver", "--port", "0", "--displace-m",
                          "nan", "0"], capture_output=True, text=True, timeout=60)
    assert bad.returncode == 2 and "--displace-m" in bad.stderr and bad.stderr.count("\n") == 1


def test_command_line_serves_cubic_interpolation(field) -> None:
    """``--interpolation cubic``: between the nodes the server answers the cubic value, as a
    mission's ``[data] interpolation = "cubic"`` samples the file."""
    lat, lon = (float(x) for x in field.grid_position_latlon_deg(23.5, 24.5))
    t = float(field.time_posix_s[1])
    reply = _served_temperature(("--interpolation", "cubic"), lat, lon, t)
    with open_field(field.path, "cubic") as cubic:
        expected = float(cubic.sample(["temperature"], lat, lon, 0.5, t).values["temperature"][0])
    linear = float(field.sample(["temperature"], lat, lon, 0.5, t).values["temperature"][0])
    assert reply["temperature"][0] == pytest.approx(expected, abs=1e-5)  # sent to 5 decimals
    assert abs(expected - linear) > 1e-2
    bad = subprocess.run([sys.executable, "-m", "oceanserver", "--port", "0", "--interpolation",
                          "spline"], capture_output=True, text=True, timeout=60)
    assert bad.returncode == 2 and "--interpolation" in bad.stderr
