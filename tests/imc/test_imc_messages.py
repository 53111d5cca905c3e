"""IMC message builders/readers and the LSF writer (no sockets)."""

from __future__ import annotations

import gzip
import math

import imcpy
import pytest

from auvsampler.imc.lsf import LsfWriter, read_lsf
from auvsampler.imc.messages import (
    CCU_ID_RANGE,
    IMCPY_DEFAULT_ID,
    build_follow_reference_start,
    build_gps_fix,
    build_plan_stop,
    build_reference,
    derive_imc_id,
    displace_deg,
    distance_m,
    format_entity_list,
    parse_entity_list,
    position_from_estimated_state,
    proximity_names,
    vehicle_imc_id,
    wants_next_reference,
)


def roundtrip(msg: imcpy.Message) -> imcpy.Message:
    return imcpy.Packet.deserialize(imcpy.Packet.serialize(msg))


def test_derived_ids_are_stable_distinct_and_in_range():
    a1, a2, b = derive_imc_id("agent-1"), derive_imc_id("agent-1"), derive_imc_id("agent-2")
    assert a1 == a2
    assert a1 != b
    for name in ("agent-1", "agent-2", "ccu-x", "auvsampler-lauv-simulator-1"):
        imc_id = derive_imc_id(name)
        assert CCU_ID_RANGE[0] <= imc_id <= CCU_ID_RANGE[1]
        assert imc_id != IMCPY_DEFAULT_ID
    # a range that contains only imcpy's default id has nothing to give
    with pytest.raises(ValueError, match="no usable id"):
        derive_imc_id("x", (IMCPY_DEFAULT_ID, IMCPY_DEFAULT_ID))
    with pytest.raises(ValueError, match="non-empty"):
        derive_imc_id("")


def test_vehicle_ids_follow_dune_for_known_names():
    assert vehicle_imc_id("lauv-simulator-1") == 0x00D1
    other = vehicle_imc_id("lauv-simulator-2")
    assert other != 0x00D1 and 0x0800 <= other <= 0x0FFF


def test_gps_fix_is_manual_input_in_radians():
    fix = roundtrip(build_gps_fix(63.43, 7.60, when_s=1_700_000_000.0))
    assert isinstance(fix, imcpy.GpsFix)
    assert fix.type == imcpy.GpsFix.TypeEnum.MANUAL_INPUT
    assert fix.validity & imcpy.GpsFix.ValidityBits.VALID_POS
    assert math.degrees(fix.lat) == pytest.approx(63.43, abs=1e-9)
    assert math.degrees(fix.lon) == pytest.approx(7.60, abs=1e-9)
    assert (fix.utc_year, fix.utc_month, fix.utc_day) == (2023, 11, 14)
    with pytest.raises(ValueError, match="latitude"):
        build_gps_fix(91.0, 0.0)
    with pytest.raises(ValueError, match="finite"):
        build_gps_fix(float("nan"), 0.0)


def test_follow_reference_start_nests_plan_as_dune_expects():
    pc = roundtrip(build_follow_reference_start("p1", 0x4123, 2, timeout_s=30.0,
                                                loiter_radius_m=10.0, request_id=70000))
    assert pc.type == imcpy.PlanControl.TypeEnum.REQUEST
    assert pc.op == imcpy.PlanControl.OperationEnum.START
    assert pc.plan_id == "p1"
    assert pc.request_id == 70000 & 0xFFFF
    spec = pc.arg
    assert isinstance(spec, imcpy.PlanSpecification)
    assert spec.plan_id == "p1" and spec.start_man_id == spec.maneuvers[0].maneuver_id
    fr = spec.maneuvers[0].data
    assert isinstance(fr, imcpy.FollowReference)
    assert (fr.control_src, fr.control_ent, fr.timeout, fr.loiter_radius) == (0x4123, 2, 30.0, 10.0)
    with pytest.raises(ValueError, match="timeout_s"):
        build_follow_reference_start("p1", 1, 2, timeout_s=-1.0)
    with pytest.raises(ValueError, match="plan_id"):
        build_follow_reference_start("", 1, 2, timeout_s=1.0)


def test_plan_stop():
    pc = roundtrip(build_plan_stop("p1", request_id=5))
    assert pc.op == imcpy.PlanControl.OperationEnum.STOP and pc.request_id == 5


def test_reference_flags_units_and_mandone():
    flags = imcpy.Reference.FlagsBits
    ref = roundtrip(build_reference(63.5, 7.5, depth_m=2.0, speed_m_s=1.6))
    assert ref.flags == flags.LOCATION | flags.SPEED | flags.Z
    assert math.degrees(ref.lat) == pytest.approx(63.5)
    assert ref.z.value == 2.0 and ref.z.z_units == imcpy.ZUnits.DEPTH
    assert ref.speed.value == pytest.approx(1.6)
    assert ref.speed.speed_units == imcpy.SpeedUnits.METERS_PS
    final = build_reference(63.5, 7.5, 0.0, 1.6, final=True, radius_m=20.0)
    assert final.flags & flags.MANDONE and final.flags & flags.RADIUS and final.radius == 20.0
    with pytest.raises(ValueError, match="depth_m"):
        build_reference(63.5, 7.5, -1.0, 1.6)
    with pytest.raises(ValueError, match="speed_m_s"):
        build_reference(63.5, 7.5, 0.0, -1.0)


def test_position_from_estimated_state_adds_offsets():
    es = imcpy.EstimatedState()
    es.lat, es.lon = math.radians(63.4), math.radians(7.6)
    es.x, es.y, es.z, es.depth = 1000.0, 500.0, 3.0, 3.0
    es.vx, es.vy = 1.2, 0.5
    es.psi = math.radians(-90.0)
    pos = position_from_estimated_state(es)
    expected = displace_deg(63.4, 7.6, 1000.0, 500.0)
    assert distance_m(pos.lat_deg, pos.lon_deg, *expected) < 0.1
    assert distance_m(63.4, 7.6, pos.lat_deg, pos.lon_deg) == pytest.approx(1118.03, abs=0.5)
    assert pos.depth_m == 3.0 and pos.speed_m_s == pytest.approx(1.3)
    assert pos.heading_deg == pytest.approx(270.0)


def test_follow_ref_state_readers():
    frs = imcpy.FollowRefState()
    st, prox = imcpy.FollowRefState.StateEnum, imcpy.FollowRefState.ProximityBits
    frs.state, frs.proximity = st.GOTO, prox.FAR
    assert not wants_next_reference(frs)
    frs.proximity = prox.XY_NEAR | prox.Z_NEAR
    assert wants_next_reference(frs)
    assert proximity_names(frs.proximity) == ["XY_NEAR", "Z_NEAR"]
    frs.state = st.ELEVATOR
    assert not wants_next_reference(frs)
    frs.state = st.HOVER
    assert wants_next_reference(frs)


def test_entity_list_format_and_parse():
    text = format_entity_list({"Plan Engine": 5, "Daemon": 0, "Navigation": 3})
    assert text == "Daemon=0;Navigation=3;Plan Engine=5"
    assert parse_entity_list(text + ";junk;x=y;=4") == {"Daemon": 0, "Navigation": 3,
                                                         "Plan Engine": 5}


@pytest.mark.parametrize("name", ["Data.lsf", "Data.lsf.gz"])
def test_lsf_writer_roundtrip(tmp_path, name):
    path = tmp_path / "log" / name
    with LsfWriter(path, src_id=0x4001) as log:
        for i in range(3):
            ref = build_reference(63.0 + i * 0.01, 7.0, 0.0, 1.5)
            ref.src = 0x4001
            ref.set_timestamp_now()
            log.write_message(ref)
    assert log.closed
    if name.endswith(".gz"):
        with gzip.open(path) as fh:
            assert fh.read(2) == b"\x54\xfe"  # IMC sync, little endian
    msgs = list(read_lsf(path))
    assert [type(m).__name__ for m in msgs] == ["LoggingControl"] + ["Reference"] * 3 + [
        "LoggingControl"]
    ops = imcpy.LoggingControl.ControlOperationEnum
    assert msgs[0].op == ops.STARTED and msgs[-1].op == ops.STOPPED
    assert math.degrees(msgs[2].lat) == pytest.approx(63.01)


def test_read_lsf_rejects_garbage_and_tolerates_truncation(tmp_path):
    bad = tmp_path / "bad.lsf"
    bad.write_bytes(b"this is not an lsf file at all")
    with pytest.raises(ValueError, match="sync marker at byte 0"):
        list(read_lsf(bad))
    good = tmp_path / "cut.lsf"
    with LsfWriter(good, src_id=1) as log:
        log.write_message(build_reference(63.0, 7.0, 0.0, 1.5))
    data = good.read_bytes()
    good.write_bytes(data[:-5])  # the STOPPED record is cut
    assert [type(m).__name__ for m in read_lsf(good)] == ["LoggingControl", "Reference"]
