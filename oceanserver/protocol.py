"""The ocean server's two request formats, independent of any socket.

Each request is one line; :func:`handle_line` turns it into one reply line (ending in ``\\n``).

Line protocol (the seed lineage's), ASCII::

    temperature,salinity lat=63.47 lon=7.52 date=20160114 time=0130 depth=0.5
    -> 7.3835,34.4871
    listvar
    -> temperature,salinity,u_east,v_north,elevation

``date`` is YYYYMMDD and ``time`` HHMM or HHMMSS, both UTC; ``depth`` (m, positive down)
defaults to 0. Values have 4 decimals. A point without value, or a bad request, is answered
``error: <reason>`` (``error: land``, ``error: outside domain``, ``error: below bottom``,
``error: unknown variable 'x'; known: ...``). Times outside the model's time axis are clamped
to its nearest step, and the reply says so after the values:
``7.3835,34.4871 time_clamped=2016-01-14T02:00:00Z`` (the step used); the JSON protocol
reports it per point. An empty line is answered ``error: empty request ...``.

JSON-lines protocol: a line starting with ``{``::

    {"id": 1, "vars": ["temperature"],
     "points": [{"lat": 63.47, "lon": 7.52, "depth": 0.5, "time": "2016-01-14T01:30:00Z"}]}
    -> {"id": 1, "values": {"temperature": [7.383475]}, "status": [null],
        "time_clamped": [false]}
    {"id": 2, "op": "listvar"}  -> {"id": 2, "vars": [...], "units": {...}}
    {"id": 3, "op": "info"}     -> variables, units, time axis, domain centre

``time`` is an ISO-8601 string (UTC when it has no offset) or POSIX seconds; ``depth``
defaults to 0. Values are rounded to 6 decimals; ``null`` where ``status`` gives the reason.
Errors: ``{"id": <id or null>, "error": {"code": ..., "message": ...}}`` with codes
``parse_error``, ``bad_request``, ``unknown_variable``, ``bad_point``, ``unknown_op``,
``too_many_points``, ``line_too_long`` and ``internal``.
"""

from __future__ import annotations

import datetime as dt
import json
import logging
import math
from collections.abc import Sequence
from typing import Any

import numpy as np

from oceanserver.field import OceanField

log = logging.getLogger(__name__)

MAX_POINTS_PER_REQUEST = 1_000_000
LINE_DECIMALS = 4
JSON_DECIMALS = 6
_UTC = dt.UTC
_EPOCH = dt.datetime(1970, 1, 1, tzinfo=_UTC)


class RequestError(ValueError):
    """A request that cannot be answered; ``code`` is the JSON error code."""

    def __init__(self, code: str, message: str):
        super().__init__(message)
        self.code = code


# ---------------------------------------------------------------------------------------------
# shared helpers
# ---------------------------------------------------------------------------------------------
def parse_iso_time_s(text: str) -> float:
    """POSIX seconds of an ISO-8601 date-time; a time without offset is UTC."""
    try:
        t = dt.datetime.fromisoformat(text.strip())
    except ValueError as exc:
        raise RequestError("bad_point", f"time {text!r} is not an ISO-8601 date-time") from exc
    if t.tzinfo is None:
        t = t.replace(tzinfo=_UTC)
    return (t - _EPOCH).total_seconds()


def iso_time(posix_s: float) -> str:
    """ISO-8601 UTC text of POSIX seconds (``...Z``)."""
    t = _EPOCH + dt.timedelta(seconds=float(posix_s))
    return t.isoformat().replace("+00:00", "Z")


def _check_variables(field: OceanField, names: Sequence[str]) -> None:
    unknown = [n for n in names if n not in field.units]
    if unknown:
        raise RequestError(
            "unknown_variable",
            f"unknown variable {', '.join(map(repr, unknown))}; known: {','.join(field.variables)}",
        )


def _sample(field: OceanField, names: list[str], lat: Any, lon: Any, depth: Any,
            time_s: Any) -> Any:
    try:
        return field.sample(names, lat, lon, depth, time_s)
    except KeyError as exc:  # raced with _check_variables only if the field changed
        raise RequestError("unknown_variable", str(exc.args[0])) from exc
    except ValueError as exc:
        raise RequestError("bad_point", str(exc)) from exc


# ---------------------------------------------------------------------------------------------
# line protocol
# ---------------------------------------------------------------------------------------------
def _line_time_s(date: str, hhmm: str) -> float:
    if len(date) != 8 or not date.isdigit():
        raise RequestError("bad_request", f"date={date!r} is not YYYYMMDD")
    if len(hhmm) not in (4, 6) or not hhmm.isdigit():
        raise RequestError("bad_request", f"time={hhmm!r} is not HHMM or HHMMSS")
    try:
        t = dt.datetime(int(date[:4]), int(date[4:6]), int(date[6:]), int(hhmm[:2]),
                        int(hhmm[2:4]), int(hhmm[4:6] or 0), tzinfo=_UTC)
    except ValueError as exc:
        raise RequestError("bad_request", f"date={date} time={hhmm}: {exc}") from exc
    return (t - _EPOCH).total_seconds()


def _number(key: str, text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise RequestError("bad_request", f"{key}={text!r} is not a number") from None
    if not math.isfinite(value):
        raise RequestError("bad_point", f"{key}={text} is not finite")
    return value


def handle_text_request(field: OceanField, text: str) -> str:
    """Answer one line-protocol request (without its newline); returns the reply text."""
    parts = text.split()
    if not parts:
        raise RequestError("bad_request", "empty request; expected e.g. 'listvar' or "
                           "'temperature lat=63.47 lon=7.52 date=20160114 time=0130 depth=0.5'")
    if parts[0] == "listvar" and len(parts) == 1:
        return ",".join(field.variables)
    names = [n for n in parts[0].split(",")]
    if any(not n for n in names):
        raise RequestError("bad_request", f"bad variable list {parts[0]!r}")
    _check_variables(field, names)
    args: dict[str, str] = {}
    for item in parts[1:]:
        key, sep, value = item.partition("=")
        if not sep or not value:
            raise RequestError("bad_request", f"expected key=value, got {item!r}")
        if key not in ("lat", "lon", "date", "time", "depth"):
            raise RequestError("bad_request", f"unknown key {key!r} (lat lon date time depth)")
        if key in args:
            raise RequestError("bad_request", f"{key} given twice")
        args[key] = value
    missing = [k for k in ("lat", "lon", "date", "time") if k not in args]
    if missing:
        raise RequestError("bad_request", f"missing {', '.join(missing)}; expected e.g. "
                           "'temperature lat=63.47 lon=7.52 date=20160114 time=0130 depth=0.5'")
    lat = _number("lat", args["lat"])
    lon = _number("lon", args["lon"])
    depth = _number("depth", args.get("depth", "0"))
    time_s = _line_time_s(args["date"], args["time"])
    res = _sample(field, names, lat, lon, depth, time_s)
    status = res.status[0]
    if status is not None:
        raise RequestError("no_value", str(status))
    reply = ",".join(f"{float(res.values[n][0]):.{LINE_DECIMALS}f}" for n in names)
    if bool(np.asarray(res.time_clamped).ravel()[0]):
        steps = field.time_posix_s
        used = min(max(time_s, float(steps[0])), float(steps[-1]))
        reply += f" time_clamped={iso_time(used)}"
    return reply


# ---------------------------------------------------------------------------------------------
# JSON-lines protocol
# ---------------------------------------------------------------------------------------------
def _is_number(v: Any) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool)


_NUMBER_TYPES = {int, float}


def _points_arrays(points: Any) -> tuple[np.ndarray, ...]:
    """(lat, lon, depth, time) columns of the request's points, checked."""
    if isinstance(points, list) and 0 < len(points) <= MAX_POINTS_PER_REQUEST:
        try:  # fast path: well-formed points, columns converted by numpy
            lat_l = [p["lat"] for p in points]
            lon_l = [p["lon"] for p in points]
            depth_l = [p.get("depth", 0.0) for p in points]
            time_l = [p["time"] for p in points]
        except (KeyError, TypeError, AttributeError):
            pass
        else:
            numbers = set(map(type, lat_l)) | set(map(type, lon_l)) | set(map(type, depth_l))
            time_types = set(map(type, time_l))
            if numbers <= _NUMBER_TYPES and (time_types <= _NUMBER_TYPES or time_types == {str}):
                if time_types == {str}:
                    try:
                        cache = {t: parse_iso_time_s(t) for t in set(time_l)}
                    except RequestError:
                        return _points_arrays_slow(points)  # names the bad point
                    tim = np.array([cache[t] for t in time_l])
                else:
                    tim = np.array(time_l, float)
                return (np.array(lat_l, float), np.array(lon_l, float),
                        np.array(depth_l, float), tim)
    return _points_arrays_slow(points)


def _points_arrays_slow(points: Any) -> tuple[np.ndarray, ...]:
    """Point by point, naming the first bad point."""
    if not isinstance(points, list):
        raise RequestError("bad_request", "'points' must be a list of {lat, lon, depth, time}")
    n = len(points)
    if n == 0:
        raise RequestError("bad_request", "'points' is empty")
    if n > MAX_POINTS_PER_REQUEST:
        raise RequestError("too_many_points", f"{n} points; at most {MAX_POINTS_PER_REQUEST}")
    lat = np.empty(n)
    lon = np.empty(n)
    depth = np.zeros(n)
    tim = np.empty(n)
    iso_cache: dict[str, float] = {}
    for k, p in enumerate(points):
        if not isinstance(p, dict):
            raise RequestError("bad_request", f"point {k} is not an object")
        try:
            la, lo, t = p["lat"], p["lon"], p["time"]
        except KeyError as exc:
            raise RequestError("bad_request", f"point {k} has no {exc.args[0]!r}") from None
        d = p.get("depth", 0.0)
        if not (_is_number(la) and _is_number(lo) and _is_number(d)):
            raise RequestError("bad_request", f"point {k}: lat, lon and depth must be numbers")
        lat[k] = la
        lon[k] = lo
        depth[k] = d
        if isinstance(t, str):
            ts = iso_cache.get(t)
            if ts is None:
                try:
                    ts = iso_cache[t] = parse_iso_time_s(t)
                except RequestError as exc:
                    raise RequestError("bad_point", f"point {k}: {exc}") from None
            tim[k] = ts
        elif _is_number(t):
            tim[k] = t
        else:
            raise RequestError("bad_request", f"point {k}: time must be an ISO-8601 string or "
                               "POSIX seconds")
    return lat, lon, depth, tim


def _json_list(values: np.ndarray) -> list:
    out = np.round(values, JSON_DECIMALS).tolist()
    if np.isnan(values).any():
        out = [None if v != v else v for v in out]
    return out


def handle_json_request(field: OceanField, req: Any) -> dict:
    """Answer one decoded JSON request; returns the reply object (``id`` included)."""
    if not isinstance(req, dict):
        raise RequestError("bad_request", "a request must be a JSON object")
    rid = _clean_id(req.get("id"))
    op = req.get("op", "sample")
    if op == "listvar":
        return {"id": rid, "vars": list(field.variables), "units": dict(field.units)}
    if op == "info":
        centre_lat, centre_lon = field.centre_latlon_deg()
        return {"id": rid, "vars": list(field.variables), "units": dict(field.units),
                "times": [iso_time(t) for t in field.time_posix_s],
                "time_posix_s": field.time_posix_s.tolist(),
                "centre_lat_deg": centre_lat, "centre_lon_deg": centre_lon,
                "data_file": field.path.name}
    if op != "sample":
        raise RequestError("unknown_op", f"unknown op {op!r}; known: sample, listvar, info")
    names = req.get("vars")
    if (not isinstance(names, list) or not names
            or not all(isinstance(n, str) for n in names)):
        raise RequestError("bad_request", "'vars' must be a non-empty list of variable names")
    _check_variables(field, names)
    lat, lon, depth, tim = _points_arrays(req.get("points"))
    if lat.size == 1:  # scalars take the reader's single-point path
        res = _sample(field, names, float(lat[0]), float(lon[0]), float(depth[0]),
                      float(tim[0]))
    else:
        res = _sample(field, names, lat, lon, depth, tim)
    status = res.status.tolist()
    return {"id": rid, "values": {n: _json_list(res.values[n]) for n in names},
            "status": status, "time_clamped": res.time_clamped.tolist()}


def _clean_id(rid: Any) -> Any:
    """The request id echoed back: a string, a finite number or null."""
    if isinstance(rid, bool) or not isinstance(rid, (str, int, float)):
        return None
    if isinstance(rid, float) and not math.isfinite(rid):
        return None
    return rid


def json_error(rid: Any, code: str, message: str) -> bytes:
    """An encoded JSON error reply line."""
    return (json.dumps({"id": rid, "error": {"code": code, "message": message}}) + "\n").encode()


def text_error(message: str) -> bytes:
    """An encoded line-protocol error reply."""
    return ("error: " + " ".join(message.split()) + "\n").encode("ascii", "replace")


# ---------------------------------------------------------------------------------------------
# entry point
# ---------------------------------------------------------------------------------------------
def is_json_line(line: bytes | bytearray) -> bool:
    return line.lstrip()[:1] == b"{"


def handle_line(field: OceanField, line: bytes) -> bytes:
    """Reply (ending in a newline) to one request line (without its newline). Never raises."""
    if is_json_line(line):
        rid = None
        try:
            text = line.decode("utf-8")
        except UnicodeDecodeError as exc:
            return json_error(None, "parse_error", f"request is not UTF-8 ({exc.reason} at "
                              f"byte {exc.start})")
        try:
            req = json.loads(text)
        except (ValueError, RecursionError) as exc:
            return json_error(None, "parse_error", f"invalid JSON: {exc}")
        if isinstance(req, dict):
            rid = _clean_id(req.get("id"))
        try:
            reply = handle_json_request(field, req)
            return (json.dumps(reply, allow_nan=False) + "\n").encode()
        except RequestError as exc:
            return json_error(rid, exc.code, str(exc))
        except Exception as exc:  # a bug: report it, keep serving
            log.exception("internal error answering a JSON request")
            return json_error(rid, "internal", f"internal error: {type(exc).__name__}: {exc}")
    try:
        text = line.decode("ascii").strip()
    except UnicodeDecodeError as exc:
        return text_error(f"request is not ASCII (byte {exc.start})")
    try:
        return (handle_text_request(field, text) + "\n").encode()
    except RequestError as exc:
        return text_error(str(exc))
    except Exception as exc:
        log.exception("internal error answering a line request")
        return text_error(f"internal error: {type(exc).__name__}: {exc}")
