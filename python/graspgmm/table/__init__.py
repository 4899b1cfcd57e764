"""``graspgmm table``: Table I of the paper, regenerated end to end.

Every row is one hand and one object through :func:`graspgmm.pipeline.run_pipeline`: generate
(the Barrett lattice or the iCub IPOPT multistart; iCub rows are skipped with a note without
cyipopt/Ipopt), fit (K, σ and components by simulated success), and two evaluations, the
geometry check off and on. Every step resumes (:mod:`graspgmm.pipeline`).

Outputs in the working folder: ``results.md`` (the whole results page, from the package's
template), ``readme.md`` (the README's result table), ``table.csv`` and ``table.json``;
``--write-docs`` writes the results page whole (``docs/results.md`` for rows of the paper's
hands, else ``docs/results-hands.md``, :func:`~graspgmm.table.markdown.docs_page`) and splices
the README's table between the page's markers.

Modules: :mod:`~graspgmm.table.rows` (the rows), :mod:`~graspgmm.table.options` (the settings),
:mod:`~graspgmm.table.run` (running them), :mod:`~graspgmm.table.records` (CSV/JSON records),
:mod:`~graspgmm.table.markdown` (the page and the README table),
:mod:`~graspgmm.table.command` (the command line).
"""

from graspgmm.pipeline import MANIFEST_VERSION, STEPS
from graspgmm.table.command import add_arguments, options_from_args, run_cli, write_outputs
from graspgmm.table.markdown import (
    HANDS_PAGE,
    MD_CLOSENESS_COLUMNS,
    MD_COLUMNS,
    MD_EXTRA_COLUMNS,
    MD_VALIDATED_COLUMNS,
    README_BEGIN,
    README_END,
    TABLE_I_PAGE,
    DocsPage,
    command_line,
    docs_page,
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
    "HANDS_PAGE",
    "MANIFEST_VERSION",
    "MD_CLOSENESS_COLUMNS",
    "MD_COLUMNS",
    "MD_EXTRA_COLUMNS",
    "MD_VALIDATED_COLUMNS",
    "README_BEGIN",
    "README_END",
    "ROWS",
    "STEPS",
    "TABLE_I_PAGE",
    "DocsPage",
    "Row",
    "RowResult",
    "TableError",
    "TableOptions",
    "add_arguments",
    "build_table",
    "command_line",
    "docs_page",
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
