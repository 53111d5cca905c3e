"""Kinematic vehicles on a simulated clock: the vehicle side of the fast simulator.

A :class:`KinematicVehicle` drives straight legs between waypoint cell centres at its set
speed, changing depth along a leg as :mod:`auvsampler.depth_profile` lays out (toward
the waypoint's depth, or a yo-yo). When the clock is about to run an event that concerns it, the
vehicle is advanced to that time: it reports its sample points (every ``sample_interval_s``)
and its track fixes (every ``track_interval_s``), each at its depth, to the mission runner, then
a fix where it is now. Its arrival is an event on the clock. :class:`SimClock` runs events in
time order, as fast as they can go; :class:`FieldSensor` reads the ocean field in process;
:class:`InProcessCarrier` moves sharing messages between vehicles on the clock.
"""

from __future__ import annotations

import heapq
import math
from collections.abc import Callable, Sequence
from typing import Any, Protocol

import numpy as np

from auvsampler.agent import Waypoint
from auvsampler.depth_profile import DEFAULT_MAX_PITCH_DEG, leg_profile
from auvsampler.grid import MissionGrid
from oceanserver import OceanField


class Reports(Protocol):
    """Where a kinematic vehicle reports (the mission runner)."""

    def fix(self, name: str, t_s: float, lat_deg: float, lon_deg: float, depth_m: float
            ) -> None: ...

    def sample_points(self, name: str, times_s: np.ndarray, lat_deg: np.ndarray,
                      lon_deg: np.ndarray, depth_m: np.ndarray) -> None: ...

    def arrived(self, name: str, t_s: float) -> None: ...


_Event = tuple[float, int, Callable[[], None], tuple[str, ...], bool]
"""One scheduled call: (time_s, seq, fn, advance, exact); the heap orders events by
(time_s, seq) alone (seq is unique), a plain tuple comparing in C."""


class SimClock:
    """Mission time that jumps from event to event. Before an event runs, the vehicles it
    concerns are advanced to its time (``advance(names, t, exact)``)."""

    def __init__(self, advance: Callable[[Sequence[str], float, bool], None] | None = None
                 ) -> None:
        self.advance = advance
        self._now_s = 0.0
        self._events: list[_Event] = []
        self._seq = 0

    @property
    def now_s(self) -> float:
        return self._now_s

    def call_at(self, time_s: float, fn: Callable[[], None], advance: Sequence[str] = (),
                exact: bool = True) -> None:
        self._seq += 1
        # a tuple compares in C: the time first, then the unique sequence number
        heapq.heappush(self._events, (max(float(time_s), self._now_s), self._seq, fn,
                                      advance if type(advance) is tuple else tuple(advance),
                                      exact))

    def run_until(self, end_s: float, progress: Callable[[float], None] | None = None) -> None:
        """Run every event before ``end_s``; the clock then stands at ``end_s``."""
        events, pop, advance = self._events, heapq.heappop, self.advance
        while events and events[0][0] < end_s:
            time_s, _, fn, names, exact = pop(events)
            self._now_s = time_s
            if names and advance is not None:
                advance(names, time_s, exact)
            if progress is not None:
                progress(time_s)
            fn()
        self._now_s = max(self._now_s, end_s)

    def run_due(self) -> None:
        """Run the events due at the current time (messages sent at the end)."""
        self.run_until(math.nextafter(self._now_s, math.inf))


class KinematicVehicle:
    """One simulated vehicle driving straight legs at constant speed, starting at ``depth_m``
    and changing depth at most ``speed_m_s * sin(max_pitch_deg)``."""

    def __init__(self, name: str, grid: MissionGrid, start_east_north_m: tuple[float, float],
                 depth_m: float, speed_m_s: float, start_time_s: float, clock: SimClock,
                 sample_interval_s: float, track_interval_s: float,
                 prefetch: Callable[[np.ndarray, np.ndarray, np.ndarray, np.ndarray], None]
                 | None = None, max_pitch_deg: float = DEFAULT_MAX_PITCH_DEG) -> None:
        self.name = name
        self.prefetch = prefetch
        """prefetch(times_s, lat_deg, lon_deg, depth_m): the sample points of a new leg, told
        to the sensor ahead (an in-process sensor reads a whole leg at once)."""
        self.grid = grid
        self.depth_m = float(depth_m)
        """The start depth."""
        self.speed_m_s = float(speed_m_s)
        self.max_pitch_deg = float(max_pitch_deg)
        self._depth_times_s: tuple[float, ...] = (float(start_time_s),)
        self._depths_m: tuple[float, ...] = (self.depth_m,)
        """Depth over time: piecewise linear through these points, held beyond."""
        self.clock = clock
        self.sample_interval_s = float(sample_interval_s)
        self.track_interval_s = float(track_interval_s)
        self.pos_m = np.array(start_east_north_m, float)
        self._pos_cell: tuple[Any, Any] | None = None
        """The cell of ``pos_m`` once asked (None: not yet since it last changed)."""
        self.leg_from_m = self.pos_m.copy()
        self.leg_to_m = self.pos_m.copy()
        self.leg_start_s = self.leg_end_s = float(start_time_s)
        self.next_sample_s = float(start_time_s)
        self.next_track_s = float(start_time_s)
        self.advanced_to_s = float(start_time_s)
        self.stopped = False
        self.reports: Reports | None = None
        """Where the vehicle reports (:meth:`bind`); it reports nothing before."""
        self._leg = 0

    def bind(self, reports: Reports) -> None:
        """Report to ``reports`` from now on. Late by necessity: the mission runner is built
        with its vehicles (it commands them) and they report to it, so one end of that cycle
        is joined after both exist."""
        self.reports = reports

    def positions_at(self, times_s: np.ndarray) -> np.ndarray:
        """(n, 2) east/north of the vehicle at times on its current leg."""
        if self.leg_end_s <= self.leg_start_s:
            return np.tile(self.leg_to_m, (len(times_s), 1))
        f = np.clip((times_s - self.leg_start_s) / (self.leg_end_s - self.leg_start_s), 0, 1)
        return self.leg_from_m + f[:, None] * (self.leg_to_m - self.leg_from_m)

    def _position_at(self, t_s: float) -> tuple[float, float]:
        """East/north at one time on the current leg (as :meth:`positions_at`, for one)."""
        start, end = self.leg_start_s, self.leg_end_s
        if end <= start:
            return float(self.leg_to_m[0]), float(self.leg_to_m[1])
        f = min(max((t_s - start) / (end - start), 0.0), 1.0)
        a, b = self.leg_from_m, self.leg_to_m
        return float(a[0] + f * (b[0] - a[0])), float(a[1] + f * (b[1] - a[1]))

    def depths_at(self, times_s: np.ndarray) -> np.ndarray:
        """Depth of the vehicle at times on its current leg (m)."""
        return np.interp(times_s, self._depth_times_s, self._depths_m)

    def _depth_at(self, t_s: float) -> float:
        if len(self._depths_m) == 1:
            return self._depths_m[0]
        return float(np.interp(t_s, self._depth_times_s, self._depths_m))

    # -- the runner's vehicle port ------------------------------------------------------------
    def go_to(self, waypoint: Waypoint, time_s: float) -> None:
        east, north = self.grid.cell_east_north_m(*waypoint.cell)
        self.leg_from_m = self.pos_m.copy()
        self.leg_to_m = np.array([float(east), float(north)])
        dist = float(np.hypot(*(self.leg_to_m - self.leg_from_m)))
        start_depth_m = self._depth_at(time_s)
        self.leg_start_s = time_s
        self.leg_end_s = time_s + max(dist / self.speed_m_s, 1e-3)
        plan = waypoint.depth_plan
        if plan.yoyo_m is None and plan.depth_m == start_depth_m:
            self._depth_times_s, self._depths_m = (time_s,), (start_depth_m,)
        else:
            profile = leg_profile(start_depth_m, plan.depth_m, plan.yoyo_m, dist,
                                  self.max_pitch_deg, dwell_m=plan.dwell_m)
            self._depth_times_s = tuple(time_s + x / self.speed_m_s
                                        for x in profile.distances_m)
            self._depths_m = profile.depths_m
        self._leg += 1
        leg = self._leg
        if self.prefetch is not None:
            n = int(math.floor((self.leg_end_s - self.next_sample_s) / self.sample_interval_s
                               + 1e-9)) + 1
            if n > 0:
                times = self.next_sample_s + self.sample_interval_s * np.arange(n)
                pts = self.positions_at(times)
                lat, lon = self.grid.east_north_m_to_latlon(pts[:, 0], pts[:, 1])
                self.prefetch(times, lat, lon, self.depths_at(times))

        def arrive() -> None:
            if leg == self._leg and not self.stopped and self.reports is not None:
                self.reports.arrived(self.name, self.leg_end_s)

        self.clock.call_at(self.leg_end_s, arrive, (self.name,))

    def stop(self, time_s: float) -> None:
        self.stopped = True
        self._depth_times_s, self._depths_m = (time_s,), (self._depth_at(time_s),)
        self.leg_from_m = self.leg_to_m = self.pos_m.copy()
        self.leg_start_s = self.leg_end_s = time_s

    # -- moving -------------------------------------------------------------------------------
    def advance(self, t_end_s: float, exact: bool = True) -> None:
        """Move to ``t_end_s``, reporting sample points, track fixes and a fix at the end.

        ``exact=False`` holds the reports back while the vehicle is still in the cell it was in
        at the last advance (nothing it reports there changes anything until it leaves the
        cell) and reports only a fix where it is now.
        """
        if t_end_s < self.advanced_to_s or self.reports is None:
            return
        reports, grid = self.reports, self.grid
        if not exact:
            east, north = self._position_at(t_end_s)
            here = self._pos_cell
            if here is None:
                here = self._pos_cell = grid.cell_of_east_north(float(self.pos_m[0]),
                                                                float(self.pos_m[1]))
            if grid.cell_of_east_north(east, north) == here:
                lat_now, lon_now = grid.east_north_m_to_latlon(east, north)
                reports.fix(self.name, t_end_s, float(lat_now), float(lon_now),
                            self._depth_at(t_end_s))
                return
        self.advanced_to_s = t_end_s
        if not self.stopped:
            dt = self.sample_interval_s
            n = int(math.floor((t_end_s - self.next_sample_s) / dt + 1e-9)) + 1
            if n > 0:
                times = self.next_sample_s + dt * np.arange(n)
                self.next_sample_s = float(times[-1] + dt)
                pts = self.positions_at(times)
                lat, lon = grid.east_north_m_to_latlon(pts[:, 0], pts[:, 1])
                reports.sample_points(self.name, times, lat, lon, self.depths_at(times))
        track_dt = self.track_interval_s
        m = int(math.floor((t_end_s - self.next_track_s) / track_dt + 1e-9)) + 1
        if m > 0:
            times = self.next_track_s + track_dt * np.arange(m)
            self.next_track_s = float(times[-1] + track_dt)
            pts = self.positions_at(times)
            lat, lon = grid.east_north_m_to_latlon(pts[:, 0], pts[:, 1])
            depths = self.depths_at(times).tolist()
            for k in range(m):
                reports.fix(self.name, float(times[k]), float(lat[k]), float(lon[k]), depths[k])
        self.pos_m = self.positions_at(np.array([t_end_s]))[0]
        self._pos_cell = None
        lat_now, lon_now = grid.east_north_m_to_latlon(self.pos_m[0], self.pos_m[1])
        reports.fix(self.name, t_end_s, float(lat_now), float(lon_now),
                    self._depth_at(t_end_s))


class FieldSensor:
    """Temperature at vehicle positions and depths from the ocean field, in process.

    Values of points told ahead (:meth:`prefetch`, a vehicle's next leg) are read in one call
    and kept per point (millisecond of mission time, microdegree of position, millimetre of
    depth) until asked for: a point asked for is answered from them once, a point told again
    replaces what was kept of it. The last legs told are kept as arrays (:class:`_Leg`: a
    vehicle asks for its leg's points a batch at a time), what is left of older ones in a
    dictionary by point.
    """

    KEPT_LEGS = 8
    """Legs kept as arrays (a fleet's vehicles' current legs)."""

    def __init__(self, field: OceanField, time_of: Callable[[np.ndarray], np.ndarray]) -> None:
        self.field = field
        self.time_of = time_of
        self.time_clamped = False
        self._ahead: dict[tuple[int, int, int, int], float] = {}
        self._legs: list[_Leg] = []
        """The last legs told ahead, oldest first: each point kept is in one of them or in
        ``_ahead``, never in two places."""

    def _read(self, times_s: np.ndarray, lat_deg: np.ndarray, lon_deg: np.ndarray,
              depth_m: np.ndarray) -> np.ndarray:
        depth = np.asarray(depth_m, float)
        if depth.size and np.all(depth == depth.flat[0]):  # one depth: read at it
            depth = depth.flat[0]
        sample = self.field.sample(["temperature"], lat_deg, lon_deg, depth,
                                   self.time_of(times_s))
        if bool(np.any(sample.time_clamped)):
            self.time_clamped = True
        return np.asarray(sample.values["temperature"], float)

    def _keep_in_dict(self, leg: _Leg) -> None:
        """Move what is left of a kept leg into the dictionary."""
        if leg.left.any():
            self._ahead.update(zip(leg.keys_at(leg.left), leg.values[leg.left].tolist(),
                                   strict=True))

    def prefetch(self, times_s: np.ndarray, lat_deg: np.ndarray, lon_deg: np.ndarray,
                 depth_m: np.ndarray) -> None:
        values = self._read(times_s, lat_deg, lon_deg, depth_m)
        key_arrays = _key_arrays(times_s, lat_deg, lon_deg, depth_m)
        if not bool(np.all(np.diff(key_arrays[0]) > 0)):  # times a millisecond apart or less
            for old in self._legs:
                self._keep_in_dict(old)
            self._legs = []
            self._ahead.update(zip(_keys(times_s, lat_deg, lon_deg, depth_m), values.tolist(),
                                   strict=True))
            return
        leg = _Leg((times_s, lat_deg, lon_deg, depth_m), key_arrays, values)
        kept = []
        for old in self._legs:  # these points replace what the kept legs held of them
            old.forget(key_arrays)
            if old.left.any():
                kept.append(old)
        while len(kept) >= self.KEPT_LEGS:
            self._keep_in_dict(kept.pop(0))
        if self._ahead:  # and what the dictionary held of them
            for k in leg.keys_at(leg.left):
                self._ahead.pop(k, None)
        self._legs = [*kept, leg]

    def request(self, times_s: np.ndarray, lat_deg: np.ndarray, lon_deg: np.ndarray,
                depth_m: np.ndarray, answer: Callable[..., None]) -> None:
        values = None
        for leg in reversed(self._legs):
            values = leg.take((times_s, lat_deg, lon_deg, depth_m))  # the points themselves
            if values is not None:
                break
        if values is None and self._legs:
            keys = _key_arrays(times_s, lat_deg, lon_deg, depth_m)
            for leg in reversed(self._legs):
                values = leg.take(keys, keys=True)
                if values is not None:
                    break
        if values is None:
            found = [self._take(k) for k in _keys(times_s, lat_deg, lon_deg, depth_m)]
            if any(v is None for v in found):
                values = self._read(times_s, lat_deg, lon_deg, depth_m)
            else:
                values = np.array(found, float)
        answer(times_s, lat_deg, lon_deg, depth_m, values)

    def _take(self, key: tuple[int, int, int, int]) -> float | None:
        """The value kept for one point, taken (None: none is)."""
        for leg in self._legs:
            k = leg.index_of(key)
            if k is not None:
                leg.left[k] = False
                return float(leg.values[k])
        return self._ahead.pop(key, None)


class _Leg:
    """The points of one leg told ahead, as given and as keys (:func:`_key_arrays`, times
    strictly increasing), with their values, and which are not yet taken."""

    def __init__(self, points: tuple[np.ndarray, ...], key_arrays: tuple[np.ndarray, ...],
                 values: np.ndarray) -> None:
        times = np.asarray(points[0], float)
        self.points = (times, *(np.broadcast_to(np.asarray(p, float), times.shape)
                                for p in points[1:]))
        self.key_arrays = key_arrays
        self.values = values
        self.left = np.ones(values.shape, bool)

    def keys_at(self, mask: np.ndarray) -> list[tuple[int, int, int, int]]:
        return list(zip(*(a[mask].tolist() for a in self.key_arrays), strict=True))

    def forget(self, key_arrays: tuple[np.ndarray, ...]) -> None:
        """Points not yet taken whose keys are among these (told again) are no longer held."""
        times = self.key_arrays[0]
        idx = np.searchsorted(times, key_arrays[0])
        inside = idx < times.size
        idx, others = idx[inside], [a[inside] for a in key_arrays]
        same = self.left[idx]
        for a, b in zip(self.key_arrays, others, strict=True):
            same &= a[idx] == b
        self.left[idx[same]] = False

    def index_of(self, key: tuple[int, int, int, int]) -> int | None:
        """Where a point not yet taken is held (None: it is not)."""
        times = self.key_arrays[0]
        k = int(np.searchsorted(times, key[0]))
        if k < times.size and self.left[k] and all(
                int(a[k]) == key[j] for j, a in enumerate(self.key_arrays)):
            return k
        return None

    def take(self, wanted: tuple[np.ndarray, ...], keys: bool = False) -> np.ndarray | None:
        """The values of these points (times, lat, lon, depth; ``keys``: their keys) when
        every one is held here and not yet taken, taking them; None otherwise (nothing is
        taken). Points equal to those told are held under their keys, so the points
        themselves are looked up first (the usual case, without making their keys)."""
        held = self.key_arrays if keys else self.points
        times = held[0]
        wanted_times = np.asarray(wanted[0], float) if not keys else wanted[0]
        idx = np.searchsorted(times, wanted_times)
        if not idx.size or idx[-1] >= times.size or not bool(np.all(np.diff(idx) > 0)):
            return None
        if not (self.left[idx].all() and all(bool(np.array_equal(a[idx], b))
                                             for a, b in zip(held, wanted, strict=True))):
            return None
        self.left[idx] = False
        return self.values[idx]


def _key_arrays(times_s: np.ndarray, lat_deg: np.ndarray, lon_deg: np.ndarray,
                depth_m: np.ndarray) -> tuple[np.ndarray, ...]:
    """The points' keys (ms, microdegrees, microdegrees, mm) as four integer arrays."""
    def ints(x: np.ndarray, scale: float) -> np.ndarray:
        return np.round(np.asarray(x, float) * scale).astype(np.int64)
    depth = np.broadcast_to(np.asarray(depth_m, float), np.shape(times_s))
    return ints(times_s, 1e3), ints(lat_deg, 1e6), ints(lon_deg, 1e6), ints(depth, 1e3)


def _keys(times_s: np.ndarray, lat_deg: np.ndarray, lon_deg: np.ndarray, depth_m: np.ndarray
          ) -> list[tuple[int, int, int, int]]:
    return list(zip(*(a.tolist() for a in _key_arrays(times_s, lat_deg, lon_deg, depth_m)),
                    strict=True))


class InProcessCarrier:
    """Sharing messages between vehicles of one process, delivered on the clock."""

    def __init__(self, clock: SimClock) -> None:
        self.clock = clock
        self.receive: Callable[[str, str, Any, float], None] | None = None
        """receive(receiver, sender, message, t_s) (:meth:`bind`); nothing is delivered
        before."""
        self.delivered = 0

    def bind(self, receive: Callable[[str, str, Any, float], None]) -> None:
        """Deliver to ``receive(receiver, sender, message, t_s)`` from now on. Late by
        necessity: the mission runner is built with its carrier (it sends through it) and the
        carrier delivers to it, so one end of that cycle is joined after both exist."""
        self.receive = receive

    def __call__(self, sender: str, receiver: str, message: Any, delay_s: float) -> None:
        when = self.clock.now_s + max(0.0, float(delay_s))

        def deliver() -> None:
            if self.receive is not None:
                self.delivered += 1
                self.receive(receiver, sender, message, when)

        self.clock.call_at(when, deliver)
