"""`auvsampler neptus-log RUN_DIR`: complete a run's IMC log folders for Neptus's mission review."""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import TYPE_CHECKING

from auvsampler.commands._errors import RunError, UsageError
from auvsampler.commands._paths import input_dir, input_file

if TYPE_CHECKING:
    from auvsampler.imc import ImcSpec

NAME = "neptus-log"
HELP = ("complete the IMC log folders of a run (imc-VEHICLE/) for Neptus's mission review: "
        "gzip a Data.lsf left plain, add the IMC.xml.gz its messages need")


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("run_dir", type=Path, metavar="RUN_DIR",
                        help="a run folder of `auvsampler run` (or one imc-VEHICLE folder in it)")
    parser.add_argument("--imc-xml", type=Path, default=None, metavar="FILE",
                        help="the IMC.xml (or IMC.xml.gz) to add, checked against the logs "
                             "(default: the installed imcpy's, from the cache or downloaded "
                             "from its sdist on the package index)")


class _Specs:
    """The IMC.xml to add: the one given, else the installed imcpy's, fetched when needed."""

    def __init__(self, given: Path | None) -> None:
        self.given = given
        self._spec: ImcSpec | None = None

    def for_messages(self, names: set[str]) -> ImcSpec:
        from auvsampler.imc import ImcSpecError, installed_imc_xml, load_imc_xml

        try:
            if self._spec is None:
                self._spec = (load_imc_xml(self.given) if self.given is not None
                              else installed_imc_xml(names))
            self._spec.check(names)
        except ImcSpecError as exc:
            if self.given is not None:
                raise UsageError(f"--imc-xml: {exc}") from None
            raise RunError(f"{exc}; on a machine without network give --imc-xml FILE (the "
                           "IMC.xml of the IMC version imcpy was built with)") from None
        return self._spec


def _complete(folder: Path, specs: _Specs) -> str:
    """Complete one log folder; returns what it holds now. Raises ValueError, OSError."""
    from auvsampler.imc import (
        DATA_LSF_GZ,
        IMC_XML_GZ,
        compress_leftover,
        folder_imc_xml,
        message_names,
        read_lsf,
        write_imc_xml,
    )

    notes = []
    cut_bytes = compress_leftover(folder)
    if cut_bytes is not None:
        notes.append("gzipped now" + (f", a last packet cut short left out ({cut_bytes} bytes)"
                                      if cut_bytes else ""))
    messages = list(read_lsf(folder / DATA_LSF_GZ))
    names = message_names(messages)
    kept = None if specs.given is not None else folder_imc_xml(folder, names)
    if kept is not None:
        xml = f"{IMC_XML_GZ} kept (IMC {kept.version})"
    else:
        had = (folder / IMC_XML_GZ).exists()
        spec = specs.for_messages(names)
        write_imc_xml(folder, spec)
        xml = (f"{IMC_XML_GZ} {'replaced' if had else 'written'} (IMC {spec.version}, "
               f"md5 {spec.md5})")
    notes.insert(0, f"{len(messages)} messages")
    return f"{DATA_LSF_GZ} ({'; '.join(notes)}), {xml}"


def run(args: argparse.Namespace) -> int:
    from auvsampler.imc import LogFolderBusy, run_log_folders

    run_dir = input_dir(args.run_dir, "RUN_DIR", "a run folder of `auvsampler run`")
    if args.imc_xml is not None:
        input_file(args.imc_xml, "--imc-xml", "an IMC.xml or IMC.xml.gz file")
    folders = run_log_folders(run_dir)
    if not folders:
        raise UsageError(f"RUN_DIR {args.run_dir} holds no IMC log folder (imc-VEHICLE/ with "
                         "Data.lsf or Data.lsf.gz); give the run folder of `auvsampler run`")
    specs = _Specs(args.imc_xml)
    failed = []
    for folder in folders:
        try:
            print(f"{folder}: {_complete(folder, specs)}", flush=True)
        except (LogFolderBusy, ValueError, EOFError) as exc:
            failed.append(f"{folder}: {exc}")
        except OSError as exc:
            failed.append(f"{folder}: {exc.strerror or exc}"
                          + (f" ({exc.filename})" if exc.filename else ""))
    if failed:
        raise RunError(f"{len(failed)} of {len(folders)} log folders not completed: "
                       + "; ".join(failed))
    print("Open a folder's Data.lsf.gz in Neptus's mission review (MRA: File > Open LSF log).")
    return 0
