"""A CF z-level file through the ocean server, the simulator and the pre-mission command."""

from __future__ import annotations

import json
import socket
from pathlib import Path

import numpy as np

from auvsampler.cli import main
from auvsampler.runs.reader import RunFolder
from oceanserver import open_field
from oceanserver.server import ServerThread

CUT = Path(__file__).resolve().parents[1] / "data" / "norkyst_cut.nc"


def _ask(address: tuple[str, int], line: bytes) -> bytes:
    with socket.create_connection(address, timeout=10.0) as sock, sock.makefile("rb") as f:
        sock.sendall(line + b"\n")
        return f.readline().rstrip(b"\n")


def test_ocean_server_answers_from_a_cf_file() -> None:
    field = open_field(CUT)
    lat, lon = (float(v) for v in field.grid_position_latlon_deg(10.3, 8.6))
    t = 1452733200.0 + 1800.0           # 2016-01-14 01:30 UTC
    ref = field.sample(["temperature", "salinity", "u_east"], lat, lon, 2.0, t)
    with ServerThread(field, port=0) as srv:
        assert _ask(srv.address, b"listvar").decode().split(",") == list(field.variables)
        reply = _ask(srv.address, f"temperature,salinity lat={lat} lon={lon} date=20160114 "
                                  "time=0130 depth=2".encode())
        assert reply.decode() == (f"{ref.values['temperature'][0]:.4f},"
                                  f"{ref.values['salinity'][0]:.4f}")
        got = json.loads(_ask(srv.address, json.dumps(
            {"id": 1, "vars": ["u_east"], "points": [{"lat": lat, "lon": lon, "depth": 2.0,
                                                      "time": t}]}).encode()))
        assert abs(got["values"]["u_east"][0] - ref.values["u_east"][0]) < 1e-6  # 6 decimals
        assert _ask(srv.address, f"temperature lat={lat} lon={lon} date=20160114 time=0130 "
                                 "depth=5000".encode()) == b"error: below bottom"


def test_sim_runs_on_a_cf_file(tmp_path: Path, capsys) -> None:
    out = tmp_path / "run"
    assert main(["sim", "--data", str(CUT), "--hours", "0.2", "--out", str(out),
                 "--no-progress"]) == 0
    summary = json.loads((out / "summary.json").read_text())
    assert summary["data_file"] == str(CUT.resolve())
    assert summary["cells_sampled"] > 0 and np.isfinite(summary["mae_final"])
    run = RunFolder.load(out)
    s = run.samples
    field = open_field(CUT)
    expected = field.sample(["temperature"], s["lat_deg"], s["lon_deg"], 0.5,
                            run.truth_time_posix_s).values["temperature"]
    np.testing.assert_allclose(s["value_c"], expected, atol=1e-9)
    # the grid is centred in the data domain
    lat0, lon0 = field.centre_latlon_deg()
    assert abs(run.grid.centre_lat_deg - lat0) < 1e-9 and abs(run.grid.centre_lon_deg - lon0) < 1e-9


def test_premission_on_a_cf_file(tmp_path: Path, capsys) -> None:
    assert main(["premission", "--data", str(CUT), "--out", str(tmp_path / "m"), "--nx", "30",
                 "--ny", "30"]) == 0
    meta = json.loads((tmp_path / "m" / "mission.json").read_text())
    assert meta["credit"].startswith("Data from The Norwegian Meteorological Institute")
    assert meta["grid"]["nx"] == 30 and meta["prior_mae_c"] > 0
