"""The configuration reference: every key of every mission-file table, written from the tables'
dataclasses (:mod:`auvsampler.mission.keys`) into ``docs/configuration.md`` between two markers.

``python -m auvsampler.mission.reference docs/configuration.md`` rewrites that section;
``--check`` exits 1 when it is not what the dataclasses say
(``tests/mission/test_config_reference.py``).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from auvsampler.mission.keys import TABLES
from auvsampler.mission.toml_text import toml_value
from auvsampler.settings import (
    SettingField,
    bounds_of,
    is_settings,
    kind_of,
    setting_fields,
    unit_of,
)

BEGIN = ("<!-- the key tables below are written by `python -m auvsampler.mission.reference "
         "docs/configuration.md` from the tables' dataclasses; edit those, not this -->")
END = "<!-- end of the generated key tables -->"


def _cell(text: str) -> str:
    return text.replace("|", "\\|")


def _default(s: SettingField) -> str:
    if s.meta.default_doc is not None:
        return s.meta.default_doc
    if s.required:
        return "required"
    value = s.default()
    if value is None:
        return "unset"
    if is_settings(type(value)):
        return "see below"
    if isinstance(value, tuple):
        value = list(value)
    return f"`{toml_value(value)}`"


def _title(table: str) -> str:
    if table == "":
        return "The top level"
    if table == "vehicles":
        return "`[[vehicles]]`"
    return f"`[{table}]`"


def key_tables() -> str:
    """The generated section: one Markdown table per mission-file table."""
    lines = [BEGIN, ""]
    for table, cls in TABLES.items():
        if table == "vehicles.planner":
            continue
        doc = " ".join((cls.__doc__ or "").split()).removeprefix(f"``[{table}]``: ")
        lines += [f"### {_title(table)}", "", doc, "",
                  "| key | type | default | unit | bounds | meaning |",
                  "| --- | --- | --- | --- | --- | --- |"]
        for s in setting_fields(cls):
            lines.append("| " + " | ".join(_cell(c) for c in (
                f"`{s.key}`", kind_of(s), _default(s), unit_of(s), bounds_of(s), s.meta.doc)
            ) + " |")
        if table == "planner":
            lines += ["", "A `[vehicles.planner]` table takes the same keys, for one vehicle."]
        lines.append("")
    lines.append(END)
    return "\n".join(lines)


def with_key_tables(page: str) -> str:
    """``page`` with its generated section replaced by the current one."""
    try:
        head, rest = page.split(BEGIN, 1)
        _, tail = rest.split(END, 1)
    except ValueError:
        raise ValueError("the page has no generated key tables (their markers are missing)"
                         ) from None
    return head + key_tables() + tail


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m auvsampler.mission.reference",
                                     description="write the mission-file key tables")
    parser.add_argument("page", type=Path, help="the Markdown page (docs/configuration.md)")
    parser.add_argument("--check", action="store_true",
                        help="only say whether the page is current (exit 1 when not)")
    args = parser.parse_args(argv)
    try:
        page = args.page.read_text(encoding="utf-8")
        current = with_key_tables(page)
    except (OSError, ValueError) as exc:
        print(f"error: {args.page}: {exc}", file=sys.stderr)
        return 2
    if args.check:
        if current != page:
            print(f"{args.page} is not current: run python -m auvsampler.mission.reference "
                  f"{args.page}", file=sys.stderr)
            return 1
        return 0
    if current != page:
        args.page.write_text(current, encoding="utf-8")
        print(f"wrote the key tables of {args.page}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
