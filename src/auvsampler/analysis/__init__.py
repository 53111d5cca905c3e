"""Post-mission figures, reports and comparisons of run folders."""

from __future__ import annotations

from typing import TYPE_CHECKING

from auvsampler.surface import public_names

if TYPE_CHECKING:
    from auvsampler.analysis.animate import animate_run, animation_model, check_format
    from auvsampler.analysis.cli_support import open_run
    from auvsampler.analysis.compare import comparison_row, fig_compare, format_table, json_rows
    from auvsampler.analysis.plot_data import NothingToPlotError
    from auvsampler.analysis.plots import save_figures
    from auvsampler.analysis.report import write_report
    from auvsampler.analysis.style import DEGREE_C

__all__ = [
    "DEGREE_C",
    "NothingToPlotError",
    "animate_run",
    "animation_model",
    "check_format",
    "comparison_row",
    "fig_compare",
    "format_table",
    "json_rows",
    "open_run",
    "save_figures",
    "write_report",
]

__getattr__, __dir__ = public_names(__name__, __file__)
