"""IMC log folders for Neptus: the IMC.xml (checked, cached, fetched), gzip at close, leftovers,
and `auvsampler neptus-log`. No network: the package index is a loopback server here."""

from __future__ import annotations

import gzip
import hashlib
import http.server
import json
import threading
import xml.dom.minidom
from pathlib import Path

import imcpy
import pytest
from imc_xml_support import fake_imc_xml, fake_sdist, gunzip

from auvsampler import cli
from auvsampler.actor.settings import (
    LSF_MESSAGES,
    ActorSettings,
    lsf_folder,
    vehicle_log_folders,
)
from auvsampler.cache import CACHE_ENV
from auvsampler.imc.imc_spec import (
    IMC_XML_ENV,
    ImcSpecError,
    cached_path,
    imcpy_message,
    imcpy_version,
    installed_imc_xml,
    parse_imc_xml,
)
from auvsampler.imc.log_folder import compress_leftover, message_names, run_log_folders
from auvsampler.imc.lsf import LsfWriter, compress_lsf, lsf_in_use, read_lsf
from auvsampler.imc.messages import build_reference
from auvsampler.mission.scenarios import load_scenario


# ----------------------------------------------------------------------------- the spec check
def test_the_check_accepts_imcpys_messages_and_refuses_other_ids_or_fields() -> None:
    spec = parse_imc_xml(fake_imc_xml(), "IMC.xml")
    assert spec.version == "5.4.30" and len(spec.md5) == 32
    spec.check(LSF_MESSAGES)
    mid, fields = imcpy_message("EstimatedState")
    assert mid == 350 and fields[:3] == ("lat", "lon", "height")
    bad_id = parse_imc_xml(fake_imc_xml(changes={"EstimatedState": (351, fields)}), "a.xml")
    with pytest.raises(ImcSpecError, match="EstimatedState has id 351, imcpy's is 350"):
        bad_id.check(LSF_MESSAGES)
    bad_id.check(["Reference"])  # only the messages named are checked
    swapped = ("lon", "lat", *fields[2:])
    with pytest.raises(ImcSpecError, match=r"has fields \(lon, lat"):
        parse_imc_xml(fake_imc_xml(changes={"EstimatedState": (350, swapped)}), "b").check(
            ["EstimatedState"])
    with pytest.raises(ImcSpecError, match="it has no message HistoricData"):
        parse_imc_xml(fake_imc_xml(["Reference"]), "c").check(["Reference", "HistoricData"])
    # spelled as IMC spells it (imcpy lower-cases): VerticalProfile's numSamples
    parse_imc_xml(fake_imc_xml(changes={"VerticalProfile": (
        111, ("parameter", "numSamples", "samples", "lat", "lon"))}), "d").check(
        ["VerticalProfile"])


def test_the_check_refuses_what_is_not_an_imc_xml() -> None:
    with pytest.raises(ImcSpecError, match="not an XML file"):
        parse_imc_xml(b"<messages version='1'>", "x")
    with pytest.raises(ImcSpecError, match="its root is <html>"):
        parse_imc_xml(b"<html/>", "x")
    with pytest.raises(ImcSpecError, match="not a readable gzip"):
        parse_imc_xml(gzip.compress(fake_imc_xml())[:100], "x")
    assert parse_imc_xml(gzip.compress(fake_imc_xml()), "x").messages  # gzip reads as well


# ----------------------------------------------------------------------------- obtaining it
class _Index:
    """A package index on loopback serving a fake imcpy sdist (JSON or HTML simple API)."""

    def __init__(self, tmp_path: Path, xml: bytes, html: bool = False, sha256: str | None = None
                 ) -> None:
        version = imcpy_version()
        self.name = f"imcpy-{version}.tar.gz"
        self.sdist = fake_sdist(tmp_path / self.name, version, xml).read_bytes()
        digest = sha256 or hashlib.sha256(self.sdist).hexdigest()
        self.requests: list[str] = []
        index = self

        class Handler(http.server.BaseHTTPRequestHandler):
            def do_GET(self) -> None:  # noqa: N802 - http.server's name
                index.requests.append(self.path)
                if self.path == "/simple/imcpy/":
                    if html:
                        body = (f'<html><body><a href="/files/{index.name}#sha256={digest}">'
                                f"{index.name}</a></body></html>").encode()
                        ctype = "text/html"
                    else:
                        body = json.dumps({"files": [{
                            "filename": index.name, "url": f"../../files/{index.name}",
                            "hashes": {"sha256": digest}}]}).encode()
                        ctype = "application/vnd.pypi.simple.v1+json"
                elif self.path == f"/files/{index.name}":
                    body, ctype = index.sdist, "application/octet-stream"
                else:
                    self.send_error(404)
                    return
                self.send_response(200)
                self.send_header("Content-Type", ctype)
                self.send_header("Content-Length", str(len(body)))
                self.end_headers()
                self.wfile.write(body)

            def log_message(self, *args: object) -> None:
                pass

        self.server = http.server.ThreadingHTTPServer(("127.0.0.1", 0), Handler)
        self.url = f"http://127.0.0.1:{self.server.server_address[1]}/simple/"
        threading.Thread(target=self.server.serve_forever, daemon=True).start()

    def close(self) -> None:
        self.server.shutdown()
        self.server.server_close()


@pytest.fixture
def no_stand_in(monkeypatch, tmp_path):
    """No $AUVSAMPLER_IMC_XML, an empty cache; returns the cache folder."""
    monkeypatch.delenv(IMC_XML_ENV, raising=False)
    monkeypatch.setenv(CACHE_ENV, str(tmp_path / "cache"))
    return tmp_path / "cache"


@pytest.mark.parametrize("html", [False, True])
def test_fetched_from_the_sdist_once_then_from_the_cache(no_stand_in, tmp_path, html) -> None:
    xml = fake_imc_xml()
    index = _Index(tmp_path, xml, html=html)
    try:
        spec = installed_imc_xml(LSF_MESSAGES, index_url=index.url)
        assert spec.xml == xml and spec.source == str(cached_path())
        assert cached_path() == no_stand_in / "imc" / f"imcpy-{imcpy_version()}-IMC.xml"
        assert cached_path().read_bytes() == xml
        assert installed_imc_xml(LSF_MESSAGES, index_url=index.url).md5 == spec.md5
        assert len(index.requests) == 2  # the index page and the sdist, once
    finally:
        index.close()


def test_a_damaged_cache_is_fetched_again(no_stand_in, tmp_path) -> None:
    cached_path().parent.mkdir(parents=True)
    cached_path().write_bytes(b"<messages")
    index = _Index(tmp_path, fake_imc_xml())
    try:
        assert installed_imc_xml(["Reference"], index_url=index.url).xml == fake_imc_xml()
    finally:
        index.close()


def test_fetch_failures_are_one_clear_error(no_stand_in, tmp_path) -> None:
    bad = _Index(tmp_path, fake_imc_xml(), sha256="0" * 64)
    try:
        with pytest.raises(ImcSpecError, match="sha256 is not the one the index gives"):
            installed_imc_xml(["Reference"], index_url=bad.url)
    finally:
        bad.close()
    wrong = _Index(tmp_path, fake_imc_xml(changes={"Reference": (1, ())}))
    try:
        with pytest.raises(ImcSpecError, match="Reference has id 1"):
            installed_imc_xml(["Reference"], index_url=wrong.url)
        assert not cached_path().exists()  # nothing unchecked is cached
        with pytest.raises(ImcSpecError, match="has no imcpy-9.9.9.tar.gz|no imcpy"):
            from auvsampler.imc.imc_spec_fetch import sdist_imc_xml
            sdist_imc_xml("9.9.9", index_url=wrong.url)
    finally:
        wrong.close()
    with pytest.raises(ImcSpecError, match="cannot download the imcpy .* sdist from 127.0.0.1:9"):
        installed_imc_xml(["Reference"], index_url="http://127.0.0.1:9/simple/")


def test_the_environment_names_a_file(monkeypatch, tmp_path) -> None:
    path = tmp_path / "IMC.xml.gz"
    path.write_bytes(gzip.compress(fake_imc_xml(version="5.4.31")))
    monkeypatch.setenv(IMC_XML_ENV, str(path))
    assert installed_imc_xml(LSF_MESSAGES).version == "5.4.31"
    monkeypatch.setenv(IMC_XML_ENV, str(tmp_path / "missing.xml"))
    with pytest.raises(ImcSpecError, match="cannot read .*missing.xml"):
        installed_imc_xml(LSF_MESSAGES)


def test_the_real_imc_xml_from_the_package_index(no_stand_in) -> None:
    """imcpy's own IMC.xml, downloaded from its sdist (skipped offline)."""
    try:
        spec = installed_imc_xml(LSF_MESSAGES, timeout_s=5.0)
    except ImcSpecError as exc:
        if "cannot download" in str(exc) or "package index" in str(exc):
            pytest.skip(f"no package index: {exc}")
        raise
    assert spec.is_imcpys and spec.md5 == imcpy.constants.MD5
    assert spec.version == imcpy.constants.VERSION
    # every message imcpy knows, not only the logged ones
    from imc_xml_support import imcpy_message_names
    spec.check(imcpy_message_names())
    root = xml.dom.minidom.parseString(spec.xml).documentElement  # a generic XML parser
    assert root.tagName == "messages" and root.getAttribute("version") == spec.version


# ----------------------------------------------------------------------------- the log folder
def _write_log(path: Path, n: int, compress: bool = True) -> LsfWriter:
    writer = LsfWriter(path, src_id=0x4001, compress_at_close=compress, flush_period_s=0.0)
    for k in range(n):
        msg = build_reference(63.4, 10.4 + k * 1e-4, 0.0, 1.0)
        msg.src = 0x4001
        msg.set_timestamp_now()
        writer.write_message(msg)
    return writer


def test_written_plain_and_locked_while_open_gzipped_at_close(tmp_path) -> None:
    folder = tmp_path / "imc-v"
    writer = _write_log(folder / "Data.lsf", 5)
    assert lsf_in_use(folder / "Data.lsf")
    with pytest.raises(RuntimeError, match="being written by another process"):
        LsfWriter(folder / "Data.lsf", src_id=1)
    assert [type(m).__name__ for m in read_lsf(folder)][:2] == ["LoggingControl", "Reference"]
    writer.close()
    assert sorted(p.name for p in folder.iterdir()) == ["Data.lsf.gz"]
    kinds = [type(m).__name__ for m in read_lsf(folder)]
    assert kinds == ["LoggingControl", *["Reference"] * 5, "LoggingControl"]
    assert message_names(read_lsf(folder)) == {"LoggingControl", "Reference", "DesiredZ",
                                               "DesiredSpeed"}


def test_a_leftover_reads_and_is_completed_without_its_cut_short_packet(tmp_path) -> None:
    folder = tmp_path / "imc-v"
    writer = _write_log(folder / "Data.lsf", 3)
    writer.close()  # then make it look like an actor killed mid-write: plain, cut short
    data = gzip.decompress((folder / "Data.lsf.gz").read_bytes())
    (folder / "Data.lsf.gz").unlink()
    (folder / "Data.lsf").write_bytes(data[:-7])
    assert len(list(read_lsf(folder))) == 4  # the last LoggingControl is cut short
    assert compress_leftover(folder) > 0
    assert sorted(p.name for p in folder.iterdir()) == ["Data.lsf.gz"]
    assert len(list(read_lsf(folder))) == 4
    assert compress_leftover(folder) is None


def test_a_log_is_gzipped_a_chunk_at_a_time_without_changing_a_byte(tmp_path, monkeypatch
                                                                      ) -> None:
    writer = _write_log(tmp_path / "imc-v" / "Data.lsf", 40)
    writer.close()
    whole = gzip.decompress((tmp_path / "imc-v" / "Data.lsf.gz").read_bytes())
    plain = tmp_path / "Data.lsf"
    plain.write_bytes(whole + whole[:9])  # a last packet cut short
    monkeypatch.setattr("auvsampler.imc.lsf.COPY_CHUNK_BYTES", 7)
    assert compress_lsf(plain) == 9
    assert gunzip(tmp_path / "Data.lsf.gz") == whole
    assert not plain.exists()


def test_data_that_is_no_lsf_is_kept_whole(tmp_path) -> None:
    plain = tmp_path / "Data.lsf"
    plain.write_bytes(b"not an lsf file at all")
    assert compress_lsf(plain) == 0
    assert gunzip(tmp_path / "Data.lsf.gz") == b"not an lsf file at all"


def test_folder_names_and_their_order(tmp_path) -> None:
    mission = load_scenario("default")
    settings = ActorSettings(mission=mission, vehicle="lauv-simulator-1", out_dir=tmp_path)
    assert lsf_folder(settings) == tmp_path / "imc-lauv-simulator-1"
    for name in ("imc-lauv-simulator-1", "imc-lauv-simulator-1-resume1",
                 "imc-lauv-simulator-1-resume10", "imc-lauv-simulator-1-resume2",
                 "imc-lauv-simulator-2"):
        (tmp_path / name).mkdir()
    settings.resume = True
    assert lsf_folder(settings) == tmp_path / "imc-lauv-simulator-1-resume3"
    assert [p.name for p in vehicle_log_folders(tmp_path, "lauv-simulator-1")] == [
        "imc-lauv-simulator-1", "imc-lauv-simulator-1-resume1",
        "imc-lauv-simulator-1-resume2", "imc-lauv-simulator-1-resume10"]
    assert run_log_folders(tmp_path) == []  # folders without Data.lsf[.gz] are none


# ----------------------------------------------------------------------------- the command
def test_neptus_log_completes_a_run_folder(tmp_path, capsys, stand_in_imc_xml) -> None:
    run = tmp_path / "run"
    _write_log(run / "imc-v" / "Data.lsf", 4).close()
    left = _write_log(run / "imc-v-resume1" / "Data.lsf", 2, compress=False)
    left.close()  # a plain leftover, no IMC.xml.gz in either
    assert cli.main(["neptus-log", str(run)]) == 0
    out = capsys.readouterr().out
    assert out.count("IMC.xml.gz written (IMC 5.4.30") == 2 and "gzipped now" in out
    for name in ("imc-v", "imc-v-resume1"):
        assert sorted(p.name for p in (run / name).iterdir()) == ["Data.lsf.gz", "IMC.xml.gz"]
        assert gunzip(run / name / "IMC.xml.gz") == stand_in_imc_xml.read_bytes()
    assert cli.main(["neptus-log", str(run / "imc-v")]) == 0
    assert "IMC.xml.gz kept" in capsys.readouterr().out
    (run / "imc-v" / "IMC.xml.gz").write_bytes(b"garbage")
    assert cli.main(["neptus-log", str(run)]) == 0
    assert "IMC.xml.gz replaced" in capsys.readouterr().out


def test_neptus_log_with_a_given_file_checks_it_against_the_log(tmp_path, capsys) -> None:
    run = tmp_path / "run"
    _write_log(run / "imc-v" / "Data.lsf", 2).close()
    given = tmp_path / "IMC.xml"
    given.write_bytes(fake_imc_xml(changes={"EstimatedState": (1, ())}, version="5.4.31"))
    # EstimatedState differs, but this log holds none: the file fits it
    assert cli.main(["neptus-log", str(run), "--imc-xml", str(given)]) == 0
    assert "IMC 5.4.31" in capsys.readouterr().out
    given.write_bytes(fake_imc_xml(changes={"Reference": (1, ())}))
    assert cli.main(["neptus-log", str(run), "--imc-xml", str(given)]) == 2
    assert "--imc-xml: " in capsys.readouterr().err


def test_neptus_log_errors_are_one_line(tmp_path, capsys, monkeypatch, stand_in_imc_xml
                                       ) -> None:
    def err(args: list[str], status: int) -> str:
        assert cli.main(["neptus-log", *args]) == status
        text = capsys.readouterr().err
        assert text.count("\n") == 1 and "Traceback" not in text, text
        return text

    assert "does not exist" in err([str(tmp_path / "nope")], 2)
    (tmp_path / "f.txt").write_text("x")
    assert "is a file" in err([str(tmp_path / "f.txt")], 2)
    assert "holds no IMC log folder" in err([str(tmp_path)], 2)
    run = tmp_path / "run"
    writer = _write_log(run / "imc-v" / "Data.lsf", 1)
    assert "being written by a running actor" in err([str(run)], 1)
    writer.close()
    bad = tmp_path / "bad.xml"
    bad.write_text("<messages")
    assert "not an XML file" in err([str(run), "--imc-xml", str(bad)], 2)
    monkeypatch.delenv(IMC_XML_ENV)
    monkeypatch.setenv(CACHE_ENV, str(tmp_path / "cache"))
    monkeypatch.setenv("PIP_INDEX_URL", "http://127.0.0.1:9/simple/")
    assert "without network give --imc-xml" in err([str(run)], 1)
    monkeypatch.setenv(IMC_XML_ENV, str(stand_in_imc_xml))
    (run / "imc-w").mkdir()
    (run / "imc-w" / "Data.lsf.gz").write_bytes(gzip.compress(b"\xfe\x54 no packet")[:-4])
    assert "1 of 2 log folders not completed: " in err([str(run)], 1)
    assert (run / "imc-v" / "IMC.xml.gz").is_file()  # the good one was completed
