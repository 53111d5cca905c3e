"""The fast simulator's shortcuts give exactly what the general code gives, bit for bit."""

from __future__ import annotations

import numpy as np
import pytest

import auvsampler.gp.cells as cells_module
from auvsampler.gp.cells import OceanCells
from auvsampler.gp.kernels import KERNELS, make_kernel
from auvsampler.grid import MissionGrid
from auvsampler.runs.files import read_table
from auvsampler.runs.layout import SAMPLE_COLUMNS, SAMPLES_FILE
from auvsampler.runs.writer import RunWriter


@pytest.mark.parametrize("centre", [(63.44, 10.35), (-33.9, 151.3), (10.0, 179.95)])
def test_one_position_converts_as_an_array_of_them(centre: tuple[float, float]) -> None:
    grid = MissionGrid(*centre, 40, 30, 137.0)
    rng = np.random.default_rng(4)
    lat = centre[0] + rng.normal(0.0, 0.3, 400)
    lon = centre[1] + rng.normal(0.0, 0.3, 400)
    lon[:20] += 360.0  # the same place a turn further east
    east, north = grid.latlon_to_east_north_m(lat, lon)
    back_lat, back_lon = grid.east_north_m_to_latlon(east, north)
    ix, iy = grid.cell_of_east_north(east, north)
    for k in range(lat.size):
        e, n = grid.latlon_to_east_north_m(float(lat[k]), float(lon[k]))
        assert (e, n) == (east[k], north[k])
        assert isinstance(e, np.float64)
        assert grid.east_north_m_to_latlon(float(east[k]), north[k]) == (back_lat[k],
                                                                        back_lon[k])
        assert grid.cell_of_east_north(east[k], float(north[k])) == (ix[k], iy[k])
    # a position on no cell at all still answers as numpy does
    with np.errstate(invalid="ignore"):
        assert grid.cell_of_east_north(float("nan"), 0.0) == tuple(
            grid.cell_of_east_north(np.array([np.nan]), np.array([0.0]))[k][0] for k in (0, 1))


def _grids() -> list[MissionGrid]:
    rng = np.random.default_rng(7)
    depths = (0.5, 2.5, 8.0, 17.5)
    layer_land = rng.random((4, 23, 17)) < np.array([0.05, 0.1, 0.2, 0.4])[:, None, None]
    return [
        MissionGrid(63.4, 10.3, 31, 19, 123.4, land=rng.random((31, 19)) < 0.2),
        MissionGrid(63.4, 10.3, 23, 17, 200.0, land=layer_land[0], depths_m=depths,
                    layer_land=layer_land | layer_land[0]),
    ]


@pytest.mark.parametrize("kernel_name", sorted(KERNELS))
@pytest.mark.parametrize("volume", [False, True])
def test_covariance_rows_by_offset_table_equal_the_kernel_of_distances(
        kernel_name: str, volume: bool, monkeypatch: pytest.MonkeyPatch) -> None:
    grid = _grids()[int(volume)]
    rng = np.random.default_rng(3)
    amplitude = rng.uniform(0.5, 2.0, grid.shape)
    vertical = None
    if volume:
        d = np.asarray(grid.depths_m)
        vertical = np.exp(-np.abs(np.subtract.outer(d, d)) / 6.0)
    cells = OceanCells(grid, amplitude=amplitude, vertical=vertical)
    kernel = make_kernel(kernel_name, 0.3, 1700.0)
    rows = rng.choice(cells.n, 70, replace=False)
    by_table = cells.kernel_rows(kernel, rows, chunk_rows=16)
    monkeypatch.setattr(cells_module, "_DISTANCE_KERNELS", frozenset())
    by_distance = cells.kernel_rows(kernel, rows, chunk_rows=16)
    assert np.array_equal(by_table, by_distance)
    if not volume:  # and both are the kernel of the distances, scaled by the amplitudes
        a = amplitude.ravel()[grid.ocean_flat_indices]
        direct = kernel(cells.distances_m(rows)) * a[rows][:, None] * a[None, :]
        np.testing.assert_allclose(by_table, direct, rtol=1e-15, atol=0)


def test_samples_written_at_once_are_the_rows_written_one_by_one(tmp_path) -> None:
    rng = np.random.default_rng(5)
    rows = [(float(k) * 1.001, "auv-a" if k % 3 else "auv-b", 63.9 + rng.normal() * 1e-3,
             8.6 + rng.normal() * 1e-3, float(rng.choice([0.5, 2.5])), rng.normal() * 900,
             rng.normal() * 900, int(rng.integers(-1, 50)), int(rng.integers(-1, 50)),
             int(rng.integers(0, 3)), 7.0 + rng.normal() * 0.1,
             int(rng.choice([1, 3, 4, 9]))) for k in range(300)]
    with RunWriter(tmp_path / "one") as w:
        for t, v, la, lo, d, e, n, i, j, layer, c, qc in rows:
            w.add_sample(t, v, la, lo, d, e, n, i, j, c, layer, qc)
    with RunWriter(tmp_path / "batch") as w:
        w.add_samples(rows[:120])
        w.add_samples(rows[120:])
        assert w.rows_written[SAMPLES_FILE] == len(rows)
    one = (tmp_path / "one" / SAMPLES_FILE).read_bytes()
    assert one == (tmp_path / "batch" / SAMPLES_FILE).read_bytes()
    assert one.count(b"\n") == len(rows) + 1


def test_sample_columns_and_the_kept_table_are_what_the_file_holds(tmp_path) -> None:
    rng = np.random.default_rng(6)
    rows = [(round(k * 1.001, 3), "auv-a" if k % 3 else "auv,b", 63.9 + rng.normal() * 1e-3,
             8.6 + rng.normal() * 1e-3, 0.5, rng.normal() * 900, -0.0, k % 50 - 1, 7, k % 3,
             float("nan") if k == 5 else 7.0 + rng.normal() * 0.1, 1) for k in range(200)]
    with RunWriter(tmp_path / "rows") as w:
        w.add_samples(rows)
    with RunWriter(tmp_path / "columns", keep_samples=True) as w:
        w.add_sample_columns([list(c) for c in zip(*rows[:77], strict=True)])
        w.add_sample_columns([list(c) for c in zip(*rows[77:], strict=True)])
        assert w.rows_written[SAMPLES_FILE] == len(rows)
    written = (tmp_path / "columns" / SAMPLES_FILE).read_bytes()
    assert written == (tmp_path / "rows" / SAMPLES_FILE).read_bytes()
    kept = w.kept_samples()
    read = read_table(tmp_path / "columns" / SAMPLES_FILE, SAMPLE_COLUMNS)
    assert kept is not None and list(kept) == list(read)
    for name in read:
        assert kept[name].dtype == read[name].dtype
        assert np.array_equal(kept[name], read[name], equal_nan=kept[name].dtype.kind == "f")
    # a row written another way: the kept rows are no longer the file's
    with RunWriter(tmp_path / "mixed", keep_samples=True) as w:
        w.add_sample_columns([list(c) for c in zip(*rows[:3], strict=True)])
        w.add_samples(rows[3:4])
        assert w.kept_samples() is None


@pytest.mark.parametrize("vehicle", ["auv-a", "auv%s-100%", "auv b ", "a\"b"])
def test_sample_arrays_of_one_value_or_many_are_written_as_the_csv_module_writes(
        tmp_path, vehicle: str) -> None:
    rng = np.random.default_rng(8)
    n = 50
    t = np.round(np.arange(n) * 1.001 + 3.0, 3)
    chunks = [  # a column of one value (a signed zero, a NaN, a float, an int) or of many
        [t, [vehicle] * n, 63.9 + rng.normal(size=n) * 1e-3, np.full(n, 8.6), np.full(n, 0.5),
         np.full(n, -0.0), np.round(rng.normal(size=n) * 900, 3), np.full(n, 7),
         rng.integers(-1, 50, n), np.zeros(n, int), np.full(n, np.nan), np.full(n, 1)],
        [t + n, [vehicle] * n, np.full(n, 63.9), rng.normal(size=n), np.full(n, 0.0),
         np.where(np.arange(n) % 2 == 0, 0.0, -0.0), np.full(n, 1e-7), rng.integers(-1, 50, n),
         np.full(n, -1), rng.integers(0, 3, n), 7.0 + rng.normal(size=n),
         np.where(np.arange(n) % 7 == 0, 4, 1)],
    ]
    with RunWriter(tmp_path / "columns", keep_samples=True) as w:
        for columns in chunks:
            w.add_sample_columns(columns)
        kept = w.kept_samples()
    with RunWriter(tmp_path / "rows") as w:
        for columns in chunks:
            w.add_samples(list(zip(*(np.asarray(c).tolist() for c in columns), strict=True)))
    written = (tmp_path / "columns" / SAMPLES_FILE).read_bytes()
    assert written == (tmp_path / "rows" / SAMPLES_FILE).read_bytes()
    read = read_table(tmp_path / "columns" / SAMPLES_FILE, SAMPLE_COLUMNS)
    assert kept is not None and len(kept) == 2 * n
    for name in read:
        assert kept[name].dtype == read[name].dtype
        assert np.array_equal(kept[name], read[name], equal_nan=kept[name].dtype.kind == "f")


def test_coefficients_scatter_onto_observed_cells_as_add_at_does() -> None:
    from auvsampler.gp.volume_backend import VolumeBackend

    grid = MissionGrid(63.47, 7.52, 9, 8, 200.0, depths_m=(0.5, 3.0, 8.0))
    cells = OceanCells(grid, vertical=np.eye(3))
    backend = VolumeBackend(cells, make_kernel("matern32", 0.02, 2000.0), np.zeros(cells.n))
    rng = np.random.default_rng(5)
    backend._obs = rng.integers(0, cells.n, 300).tolist()  # many cells observed repeatedly
    coef = rng.standard_normal((7, 300))
    coef[0, :4] = -0.0
    want = np.zeros((7, cells.n))
    np.add.at(want.T, np.asarray(backend._obs), coef.T)
    got = backend._on_observed(coef)
    assert got.shape == want.shape
    assert np.array_equal(got.view(np.int64), want.view(np.int64))  # bit for bit, signs too


def test_samples_aggregated_a_run_at_a_time_are_those_aggregated_one_by_one() -> None:
    from auvsampler.agent.aggregation import CellAggregator

    rng = np.random.default_rng(11)
    n = 2000
    # runs of samples in one cell (some in none), on up to three layers, values whose sums
    # depend on the order they are added in
    run_cells = rng.integers(0, 4, 300)
    ix = np.repeat(run_cells, rng.integers(1, 15, 300))[:n]
    iy = np.zeros_like(ix)
    in_cell = np.repeat(rng.random(300) > 0.15, 15)[:len(ix)]
    k = len(ix)
    times = np.cumsum(rng.uniform(0.5, 1.5, k))
    values = rng.normal(7.0, 3.0, k) * 10.0 ** rng.integers(-3, 4, k)
    layers = rng.integers(0, 3, k)
    one, many = CellAggregator("auv-a", 1e-4), CellAggregator("auv-a", 1e-4)
    want = []
    for t, i, j, c, v, layer in zip(times.tolist(), ix.tolist(), iy.tolist(), in_cell.tolist(),
                                   values.tolist(), layers.tolist(), strict=True):
        want += one.add(t, (i, j) if c else None, v, layer)
    got = []
    for chunk in np.array_split(np.arange(k), 37):  # chunks that split runs
        got += many.add_many(times[chunk], ix[chunk], iy[chunk], in_cell[chunk], values[chunk],
                             layers[chunk])
    want += one.close()
    got += many.close()
    assert len(want) > 100
    assert got == want


@pytest.mark.parametrize("volume", [False, True])
def test_covariance_rows_of_another_kernel_on_the_same_cells_are_that_kernel_s(volume: bool):
    grid = _grids()[int(volume)]
    vertical = None
    if volume:
        d = np.asarray(grid.depths_m)
        vertical = np.exp(-np.abs(np.subtract.outer(d, d)) / 6.0)
    cells = OceanCells(grid, vertical=vertical)
    rows = np.arange(0, cells.n, 7)
    first, second = make_kernel("matern32", 0.3, 1700.0), make_kernel("matern32", 0.3, 900.0)
    cells.kernel_rows(first, rows)  # its offset table is kept...
    again = cells.kernel_rows(second, rows)  # ...and replaced for another kernel
    assert np.array_equal(again, OceanCells(grid, vertical=vertical).kernel_rows(second, rows))
    assert not np.array_equal(again, cells.kernel_rows(first, rows))


class _CountingField:
    """A field whose every read differs (its values carry the read's number): which values a
    sensor answered from what it kept, and which it read again, shows in them."""

    def __init__(self) -> None:
        self.reads = 0

    def sample(self, variables, lat_deg, lon_deg, depth_m, time_posix_s):
        from oceanserver.field import FieldSample

        self.reads += 1
        lat = np.asarray(lat_deg, float)
        values = lat * 10.0 + np.asarray(lon_deg, float) + np.asarray(time_posix_s) * 1e-3 + \
            np.broadcast_to(np.asarray(depth_m, float), lat.shape) * 1e-2 + 1000.0 * self.reads
        return FieldSample({"temperature": values}, np.full(lat.shape, None, object),
                           np.zeros(lat.shape, bool))


class _KeptByPoint:
    """The sensor's rule as one dictionary by point: a leg told ahead replaces what was kept
    of its points, a point asked for is taken, a batch with any point not kept is read anew."""

    def __init__(self, field: _CountingField) -> None:
        self.field, self.kept = field, {}

    def _keys(self, t, lat, lon, depth):
        d = np.broadcast_to(np.asarray(depth, float), np.shape(t))
        return list(zip(*(np.round(np.asarray(x, float) * s).astype(np.int64).tolist()
                          for x, s in ((t, 1e3), (lat, 1e6), (lon, 1e6), (d, 1e3))),
                        strict=True))

    def _read(self, t, lat, lon, depth):
        return np.asarray(self.field.sample(["temperature"], lat, lon, depth, t)
                          .values["temperature"], float)

    def prefetch(self, t, lat, lon, depth):
        self.kept.update(zip(self._keys(t, lat, lon, depth), self._read(t, lat, lon, depth)
                             .tolist(), strict=True))

    def request(self, t, lat, lon, depth, answer):
        found = [self.kept.pop(k, None) for k in self._keys(t, lat, lon, depth)]
        answer(t, lat, lon, depth, self._read(t, lat, lon, depth) if None in found
               else np.array(found, float))


def _leg(t0_s: float, n: int, dt_s: float = 1.0, lat0: float = 63.4, depth: float = 0.5):
    t = t0_s + dt_s * np.arange(n)
    return t, lat0 + 1e-5 * (t - t0_s), 10.3 + 2e-5 * (t - t0_s), np.full(n, depth)


def _sub(points, sl):
    return tuple(np.asarray(p)[sl] for p in points)


def test_the_sensor_answers_a_leg_kept_as_arrays_as_one_kept_by_point() -> None:
    from auvsampler.vehicles.kinematic import FieldSensor

    leg1, leg2 = _leg(0.0, 50), _leg(30.0, 40, lat0=63.41)
    shared = _leg(60.0, 10)  # a third leg passing through leg 2's last points, alike
    leg3 = tuple(np.concatenate([a, b]) for a, b in zip(_sub(leg2, slice(30, 40)),
                                                        _leg(70.0, 20), strict=True))
    fine = _leg(200.0, 30, dt_s=2e-4)  # times a millisecond apart or less: kept by point
    steps = [
        ("prefetch", leg1), ("request", _sub(leg1, slice(0, 10))),
        ("request", _sub(leg1, slice(10, 20))),
        ("request", _sub(leg1, slice(15, 25))),         # some taken already: read anew
        ("prefetch", leg2),                             # leg 1's rest is kept by point
        ("request", _sub(leg1, slice(25, 30))),         # from the earlier leg
        ("request", _sub(leg2, slice(0, 12))),
        ("request", tuple(np.concatenate([a, b]) for a, b in zip(
            _sub(leg1, slice(30, 32)), _sub(leg2, slice(12, 14)), strict=True))),
        ("request", tuple(np.concatenate([a, a]) for a in _sub(leg2, slice(14, 15)))),
        ("request", _sub(leg2, slice(30, 32))),
        ("prefetch", leg3),                             # replaces leg 2's rest of its points
        ("request", _sub(leg2, slice(30, 31))),         # taken from leg 3 already: read anew
        ("request", _sub(leg2, slice(32, 36))),         # leg 3's, not leg 2's
        ("request", _sub(leg3, slice(6, 20))),
        ("request", tuple(np.asarray(a) * (1.0 + 1e-15) for a in _sub(leg3, slice(20, 25)))),
        ("request", tuple(np.asarray(a) * (1.0 + 1e-15) for a in _sub(leg3, slice(20, 22)))),
        ("request", _sub(leg3, slice(25, 30))),
        ("prefetch", fine), ("request", _sub(fine, slice(0, 10))),
        ("request", _sub(leg2, slice(36, 40))),
        ("request", shared),
        ("request", _sub(fine, slice(10, 30))), ("request", _sub(fine, slice(10, 12))),
        ("request", tuple(np.asarray(p)[:0] for p in leg1)),
        ("request", _sub(leg2, slice(31, 32))),         # left of leg 3, kept by point since
        ("prefetch", _sub(leg1, slice(40, 50))),        # leg 1's rest told again
        ("request", _sub(leg1, slice(40, 45))),
        ("request", _sub(leg1, slice(40, 42))),         # taken already: read anew
        ("request", _sub(leg1, slice(45, 50))),
    ]
    got_field, want_field = _CountingField(), _CountingField()
    sensor = FieldSensor(got_field, lambda t: np.asarray(t, float))
    reference = _KeptByPoint(want_field)
    for k, (kind, points) in enumerate(steps):
        if kind == "prefetch":
            sensor.prefetch(*points)
            reference.prefetch(*points)
            continue
        got: list[np.ndarray] = []
        want: list[np.ndarray] = []
        sensor.request(*points, lambda *a, out=got: out.append(a[-1]))
        reference.request(*points, lambda *a, out=want: out.append(a[-1]))
        assert got[0].dtype == want[0].dtype
        assert np.array_equal(got[0], want[0]), f"step {k}"
        assert got_field.reads == want_field.reads, f"step {k}"
    assert want_field.reads > 8  # the steps read anew, and answered from what was kept


def test_the_sensor_answers_a_fleet_s_legs_as_one_kept_by_point() -> None:
    # vehicles telling their legs in turn (more of them than legs are kept as arrays), asking
    # a batch at a time, some batches left unasked, some legs passing through others' points
    from auvsampler.vehicles.kinematic import FieldSensor

    rng = np.random.default_rng(2)
    got_field, want_field = _CountingField(), _CountingField()
    sensor = FieldSensor(got_field, lambda t: np.asarray(t, float))
    reference = _KeptByPoint(want_field)
    told: list[tuple[np.ndarray, ...]] = []
    where = {v: [None, 0] for v in range(FieldSensor.KEPT_LEGS + 3)}
    for step in range(600):
        v = int(rng.integers(0, len(where)))
        leg, at = where[v]
        if leg is None or at >= len(leg[0]) or rng.random() < 0.05:
            leg = _leg(1000.0 * v + 10.0 * step, int(rng.integers(5, 60)), lat0=63.0 + v)
            if told and rng.random() < 0.3:  # through points told before
                other = told[int(rng.integers(0, len(told)))]
                leg = tuple(np.concatenate([a, b[: len(b) // 2]]) for a, b in zip(
                    leg, other, strict=True))
                order = np.argsort(leg[0], kind="stable")
                leg = tuple(a[order] for a in leg)
            told.append(leg)
            where[v] = [leg, 0]
            sensor.prefetch(*leg)
            reference.prefetch(*leg)
            continue
        n = int(rng.integers(1, 12))
        points = _sub(leg, slice(at, at + n))
        where[v][1] = at + n + int(rng.random() < 0.1)  # now and then a point left unasked
        got: list[np.ndarray] = []
        want: list[np.ndarray] = []
        sensor.request(*points, lambda *a, out=got: out.append(a[-1]))
        reference.request(*points, lambda *a, out=want: out.append(a[-1]))
        assert np.array_equal(got[0], want[0]), f"step {step}"
        assert got_field.reads == want_field.reads, f"step {step}"
    assert want_field.reads > 100


@pytest.mark.parametrize("layers", [1, 3])
def test_front_position_with_the_truth_s_distances_kept_is_computed_afresh(layers: int) -> None:
    from auvsampler.mission.features import TruthFeatures, _mean_distance_m, front_mask

    rng = np.random.default_rng(layers)
    shape = (layers, 30, 24) if layers > 1 else (30, 24)
    x = np.linspace(0.0, 3.0, 30)[:, None] + np.linspace(0.0, 1.0, 24)[None, :]
    truth = 7.0 + np.tanh((x - 1.5) * 4.0) + rng.normal(0.0, 0.01, shape)
    land = rng.random(shape[-2:]) < 0.1
    features = TruthFeatures.of_truth(truth, np.broadcast_to(land, shape), 150.0)
    for k in range(4):  # maps of the same truth, the kept distances reused
        pred = truth + rng.normal(0.0, 0.3 * k, shape)
        pred[rng.random(shape) < 0.05] = np.nan
        sea = features.sea & np.isfinite(pred)
        mapped = front_mask(pred, sea, 150.0, features.front_fraction)
        a, na = _mean_distance_m(features.front, mapped, 150.0)
        b, nb = _mean_distance_m(mapped, features.front, 150.0)
        assert features.front_position_m(pred) == (a + b) / (na + nb)


@pytest.mark.parametrize("relay_after_s", [None, 0.0, 12.0])
def test_cells_due_to_a_peer_that_acknowledged_all_are_those_the_general_count_finds(
        relay_after_s: float | None, monkeypatch: pytest.MonkeyPatch) -> None:
    # two exchanges fed alike (own cells, peers' cells, acknowledgements and silences at
    # random), one of them never taking the shortcut: every tick the same cells are due
    from auvsampler.agent.peer_exchange import PeerExchange, PeerStatus, SharedCell

    rng = np.random.default_rng(8)
    fleet = ["a", "b", "c", "d"]
    fast, general = (PeerExchange("a", fleet[1:], resend_after_s=10.0, silence_s=30.0,
                                  relay_after_s=relay_after_s) for _ in range(2))
    monkeypatch.setattr(general, "_all_acknowledged", lambda rec: False)
    made = {v: 0 for v in fleet}
    shortcuts = 0
    for step in range(1500):
        t = 5.0 * step
        source = fleet[int(rng.integers(0, 4))]
        if rng.random() < 0.15:  # a new cell of one vehicle, held here
            cell = SharedCell(source, made[source], (int(rng.integers(0, 9)), 0), 7.0,
                              1e9 + t)
            made[source] += 1
            for ex in (fast, general):
                if source == "a":
                    ex.add_own([cell])
                else:
                    ex.receive(source, [cell], t)
        peer = fleet[1 + int(rng.integers(0, 3))]
        if rng.random() < 0.5:  # its state, acknowledging all or part of what it holds
            acks = {v: int(rng.integers(0, made[v] + 1)) if rng.random() < 0.5 else made[v]
                    for v in fleet if v != peer}
            for ex in (fast, general):
                ex.on_status(peer, PeerStatus(peer, 1e9 + t, acks=dict(acks)), t)
        fast.newly_silent(t)
        general.newly_silent(t)
        for p in fleet[1:]:
            shortcuts += fast._all_acknowledged(fast.peers[p])
            assert fast.due_cells(p, t) == general.due_cells(p, t), (step, p)
    assert shortcuts > 100
