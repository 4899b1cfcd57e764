"""``graspgmm table``: Table I of the paper, regenerated end to end.

Every row is one hand and one object through :func:`graspgmm.pipeline.run_pipeline`: generate
(the Barrett lattice or the iCub IPOPT multistart; iCub rows are skipped with a note without
cyipopt/Ipopt), fit (K, σ and components by simulated success), and two evaluations, the
geometry check off and on. Every step resumes (:mod:`graspgmm.pipeline`).

Outputs in the working folder: ``results.md`` (the whole results page, from the package's
template), ``readme.md`` (the README's result table), ``table.csv`` and ``table.json``;
``--write-docs`` writes ``docs/results.md`` whole and splices the README's table between its
markers.

Modules: :mod:`~graspgmm.table.rows` (the rows), :mod:`~graspgmm.table.options` (the settings),
:mod:`~graspgmm.table.run` (running them), :mod:`~graspgmm.table.records` (CSV/JSON records),
:mod:`~graspgmm.table.markdown` (the page and the README table),
:mod:`~graspgmm.table.command` (the command line).
"""

from graspgmm.pipeline import MANIFEST_VERSION, STEPS
from graspgmm.table.command import add_arguments, options_from_args, run_cli, write_outputs
from graspgmm.table.markdown import (
    MD_COLUMNS,
    MD_EXTRA_COLUMNS,
    README_BEGIN,
    README_END,
    command_line,
    render_page,
    render_readme,
    render_tables,
    splice,
)
from graspgmm.table.options import (
    DEFAULT_QUERIES,
    TableOptions,
)
from graspgmm.table.records import estimate_full_seconds, table_records
from graspgmm.table.rows import (
    DEFAULT_CANDIDATES,
    DEFAULT_STARTS,
    ROWS,
    Row,
    TableError,
    resolve_rows,
)
from graspgmm.table.run import RowResult, build_table

__all__ = [
    "DEFAULT_CANDIDATES",
    "DEFAULT_QUERIES",
    "DEFAULT_STARTS",
    "MANIFEST_VERSION",
    "MD_COLUMNS",
    "MD_EXTRA_COLUMNS",
    "README_BEGIN",
    "README_END",
    "ROWS",
    "STEPS",
    "Row",
    "RowResult",
    "TableError",
    "TableOptions",
    "add_arguments",
    "build_table",
    "command_line",
    "estimate_full_seconds",
    "options_from_args",
    "render_page",
    "render_readme",
    "render_tables",
    "resolve_rows",
    "run_cli",
    "splice",
    "table_records",
    "write_outputs",
]
