"""The table as Markdown: the whole results page from its template, and the README's table.

A run's page is :func:`render_page`, written whole, and its README table is
:func:`render_readme` of the same records, spliced between its page's markers. Two pages exist
(:func:`docs_page`): ``docs/results.md`` for a run with rows of the paper's hands, spliced
between :data:`README_BEGIN` and :data:`README_END`, and ``docs/results-hands.md`` for a run of
the other hands only (the grippers, a user's hand file). Nothing in either is typed by hand.
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from dataclasses import dataclass
from importlib import resources
from pathlib import Path

from graspgmm.table.options import TableOptions
from graspgmm.table.records import estimate_full_seconds, table_records
from graspgmm.table.rows import Row, TableError
from graspgmm.table.run import RowResult

__all__ = [
    "HANDS_PAGE",
    "MD_CLOSENESS_COLUMNS",
    "MD_COLUMNS",
    "MD_EXTRA_COLUMNS",
    "MD_VALIDATED_COLUMNS",
    "README_BEGIN",
    "README_END",
    "TABLE_I_PAGE",
    "DocsPage",
    "check_markers",
    "command_line",
    "docs_page",
    "render_page",
    "render_readme",
    "render_tables",
    "splice",
]

README_BEGIN = "<!-- results:begin -->"
README_END = "<!-- results:end -->"


@dataclass(frozen=True)
class DocsPage:
    """Where ``graspgmm table --write-docs`` writes a run.

    Attributes
    ----------
    file : str
        The page's file name in the repository's ``docs/``.
    title : str
        The page's title, after "Results: ".
    begin, end : str
        The README's markers around the run's table.
    """

    file: str
    title: str
    begin: str
    end: str


#: The page of the paper's hands' rows (the Barrett and iCub hands).
TABLE_I_PAGE = DocsPage("results.md", "Table I", README_BEGIN, README_END)
#: The page of the hands the paper did not test: the grippers and hand files.
HANDS_PAGE = DocsPage(
    "results-hands.md", "Hands beyond the paper", "<!-- hands:begin -->", "<!-- hands:end -->"
)


#: The hands of the paper's experiments: their rows go on :data:`TABLE_I_PAGE`.
PAPER_HANDS = ("barrett", "icub")


def docs_page(rows: Sequence[Row]) -> DocsPage:
    """:data:`TABLE_I_PAGE` when any of ``rows`` is of a hand of the paper
    (:data:`PAPER_HANDS`), else :data:`HANDS_PAGE`: a run of the grippers alone does not
    overwrite Table I's page."""
    return TABLE_I_PAGE if any(r.hand in PAPER_HANDS for r in rows) else HANDS_PAGE


#: Columns of the Table I Markdown table (the paper's in brackets in each cell).
MD_COLUMNS = (
    "row",
    "robot/object",
    "training size",
    "quality train",
    "K",
    "success",
    "quality result",
    "time mean (µs)",
    "time variance (µs²)",
)
#: Columns of the second Markdown table (beyond the paper).
MD_EXTRA_COLUMNS = (
    "row",
    "success, check off / on",
    "collision-free, off / on",
    "check: fallbacks",
    "force-closure, off / on",
    "robust success, off / on",
    "lift rate, off / on (95% interval of on)",
    "baseline success / robust",
    "plan µs, Python call: off / on",
    "plan µs, core batch: off / on",
    "wall s: generate / fit / evaluate",
)


def _pct(x) -> str:
    return "–" if x is None else f"{100 * x:.1f}%"


def _pct0(x) -> str:
    return "–" if x is None else f"{100 * x:.0f}%"


def _interval_pct(lo, hi) -> str:
    """`` (81–94%)``, or nothing without an interval."""
    return "" if lo is None else f" ({100 * lo:.0f}–{100 * hi:.0f}%)"


def _num(x, fmt: str) -> str:
    return "–" if x is None else format(x, fmt)


def _paper(x, fmt: str) -> str:
    return "" if x is None else f" ({format(x, fmt)})"


def _paper_pct(x) -> str:
    return "" if x is None else f" ({100 * x:.0f}%)"


def _table(columns: Sequence[str], rows: list[list[str]]) -> list[str]:
    lines = ["| " + " | ".join(columns) + " |", "|" + "---|" * len(columns)]
    return lines + ["| " + " | ".join(cells) + " |" for cells in rows]


def _main_rows(recs: list[dict]) -> list[list[str]]:
    return [
        [
            rec["row"],
            f"{rec['robot']}/{rec['object']}",
            _num(rec["training_size"], "d") + _paper(rec["paper_training_size"], "d"),
            _num(rec["quality_train"], ".4f") + _paper(rec["paper_quality_train"], ".4f"),
            _num(rec["components"], "d") + _paper(rec["paper_components"], "d"),
            _pct(rec["success"]) + _paper_pct(rec["paper_success"]),
            _num(rec["quality_result"], ".4f") + _paper(rec["paper_quality_result"], ".4f"),
            _num(rec["time_mean_us"], ".2f") + _paper(rec["paper_time_mean_us"], ",.0f"),
            _num(rec["time_var_us2"], ".3f") + _paper(rec["paper_time_var_us2"], ",.0f"),
        ]
        for rec in recs
    ]


def _extra_rows(recs: list[dict]) -> list[list[str]]:
    def wall(rec: dict) -> str:
        text = " / ".join(
            _num(rec[k], ".0f") for k in ("seconds_generate", "seconds_fit", "seconds_evaluate")
        )
        if rec["seconds_evaluate_checked"] is not None:
            text += f" + {rec['seconds_evaluate_checked']:.0f}"
        return text

    return [
        [
            rec["row"],
            f"{_pct(rec['success'])} / {_pct(rec['success_checked'])}",
            f"{_pct(rec['collision_free'])} / {_pct(rec['collision_free_checked'])}",
            _pct(rec["fallback_rate_checked"]),
            f"{_pct(rec['force_closure'])} / {_pct(rec['force_closure_checked'])}",
            f"{_pct(rec['robust_success'])} / {_pct(rec['robust_success_checked'])}",
            f"{_pct(rec['lift_rate'])} / {_pct(rec['lift_rate_checked'])}"
            + _interval_pct(rec["lift_rate_checked_ci95_low"], rec["lift_rate_checked_ci95_high"]),
            f"{_pct(rec['baseline_success'])} / {_pct(rec['baseline_robust_success'])}",
            f"{_num(rec['time_mean_us'], '.2f')} / {_num(rec['time_mean_us_checked'], '.2f')}",
            f"{_num(rec['core_batch_us'], '.3f')} / {_num(rec['core_batch_us_checked'], '.3f')}",
            wall(rec),
        ]
        for rec in recs
    ]


#: Columns of the third Markdown table: how close, steady and varied the grasps are.
MD_CLOSENESS_COLUMNS = (
    "row",
    "hand motion, median cm / °: planner (nearest grasp)",
    "grasp jump for a query moved 1 cm, 5°, median / p95 cm: planner (nearest grasp)",
    "choice switched: planner (nearest grasp)",
    "distinct grasps: planner (nearest grasp)",
)


def _closeness_rows(recs: list[dict]) -> list[list[str]]:
    def motion(rec: dict, pre: str, suf: str) -> str:
        m, d = rec[f"{pre}hand_motion_m{suf}"], rec[f"{pre}hand_motion_deg{suf}"]
        return "–" if m is None else f"{100 * m:.1f} / {d:.0f}"

    def jump(rec: dict, pre: str, suf: str) -> str:
        m, p = rec[f"{pre}jump_median_m{suf}"], rec[f"{pre}jump_p95_m{suf}"]
        return "–" if m is None else f"{100 * m:.1f} / {100 * p:.1f}"

    def pair(f, rec: dict) -> str:
        return f"{f(rec, '', '_checked')} ({f(rec, 'baseline_', '')})"

    return [
        [
            rec["row"],
            pair(motion, rec),
            pair(jump, rec),
            f"{_pct(rec['switch_rate_checked'])} ({_pct(rec['baseline_switch_rate'])})",
            f"{_num(rec['distinct_grasps_checked'], 'd')} "
            f"({_num(rec['baseline_distinct_grasps'], 'd')})",
        ]
        for rec in recs
        if rec["distinct_grasps_checked"] is not None
    ]


#: Columns of the fourth Markdown table: the nearest validated training grasp.
MD_VALIDATED_COLUMNS = (
    "row",
    "validated training grasps",
    "success / robust success",
    "lift rate",
    "hand motion, median cm / °",
    "grasp jump, median / p95 cm",
    "distinct grasps",
    "lookup µs, core median",
)


def _validated_rows(recs: list[dict]) -> list[list[str]]:
    return [
        [
            rec["row"],
            f"{rec['validated_count']} of {rec['training_size']}",
            f"{_pct(rec['validated_success'])} / {_pct(rec['validated_robust_success'])}",
            _pct(rec["validated_lift_rate"]),
            "–"
            if rec["validated_hand_motion_m"] is None
            else f"{100 * rec['validated_hand_motion_m']:.1f} / "
            f"{rec['validated_hand_motion_deg']:.0f}",
            "–"
            if rec["validated_jump_median_m"] is None
            else f"{100 * rec['validated_jump_median_m']:.1f} / "
            f"{100 * rec['validated_jump_p95_m']:.1f}",
            _num(rec["validated_distinct_grasps"], "d"),
            _num(rec["validated_lookup_us"], ".2f"),
        ]
        for rec in recs
        if rec["validated_count"] is not None
    ]


def _settings(results: Sequence[RowResult], opts: TableOptions) -> str:
    comp = (
        f"K by grasp success on {opts.success_queries} queries per K (seed "
        f"{opts.success_seed}), sweep K = {opts.k_range[0]}…{opts.k_range[1]} step {opts.k_step}"
        if opts.components == "success"
        else f"K rule `{opts.components}`"
    )
    sizes = ", ".join(f"{r.row.name} {r.size}" for r in results if r.size)
    sigma = "by success" if opts.sigma is None else format(opts.sigma, "g")
    return (
        f"{opts.queries} evaluation queries (seed {opts.seed}, σ = {sigma}), lift test on the "
        f"first {min(opts.lift_queries, opts.queries)} queries; {comp}; `{opts.encoding}` "
        f"encoding; generator sizes (lattice candidates, iCub IPOPT starts): {sizes}; "
        f"{opts.workers} worker(s)."
    )


def render_tables(results: Sequence[RowResult], opts: TableOptions) -> str:
    """The paper's columns, the columns beyond the paper, and the notes of the run."""
    recs = table_records(results)
    paper = any(rec["paper_success"] is not None for rec in recs)
    lines = [
        "Our value first, the paper's in brackets." if paper else "No row is in the paper.",
        "",
        *_table(MD_COLUMNS, _main_rows(recs)),
        "",
        "Beyond the paper:",
        "",
        *_table(MD_EXTRA_COLUMNS, _extra_rows(recs)),
    ]
    closeness = _closeness_rows(recs)
    if closeness:  # rows evaluated before these measures existed have none
        lines += [
            "",
            "How close to the hand, how steady and how varied the grasps are, check on (the "
            "nearest training grasp in brackets; distinct: clusters at 5 mm and 5°):",
            "",
            *_table(MD_CLOSENESS_COLUMNS, closeness),
        ]
    validated = _validated_rows(recs)
    if validated:
        lines += [
            "",
            "The nearest validated training grasp (replayed, lift-tested and perturbed three "
            "times before it is stored; judged on the checked evaluation's queries):",
            "",
            *_table(MD_VALIDATED_COLUMNS, validated),
        ]
    notes = [f"`{r.row.name}`: {r.note}" for r in results if r.note]
    est = [
        (r.row.name, estimate_full_seconds(rec, opts, r.row))
        for r, rec in zip(results, recs, strict=True)
    ]
    est = [(n, e) for n, e in est if e is not None]
    if est:
        notes.append(
            "Linear extrapolation of the measured wall times to the default settings (the rows' "
            "generator sizes, 3,000 queries, 300 success queries per K), same workers: "
            + ", ".join(f"{n} ≈ {e / 60:.0f} min" for n, e in est)
            + "."
        )
    if notes:
        lines += ["", *[f"* {n}" for n in notes]]
    return "\n".join(lines)


def _render_paper(results: Sequence[RowResult]) -> str:
    recs = [r for r in table_records(results) if r["paper_success"] is not None]
    if not recs:
        return "No row of this run has a counterpart in the paper's Table I."
    rows = [
        [
            f"{rec['robot']}/{rec['object']}",
            f"{_pct(rec['success_checked'])} / {_pct(rec['success'])}",
            _pct0(rec["paper_success"]),
            f"{_num(rec['components'], 'd')} ({rec['paper_components']})",
            f"{_num(rec['time_mean_us'], '.2f')} ({rec['paper_time_mean_us']:,.0f})",
        ]
        for rec in recs
    ]
    cols = ("robot/object", "success, check on / off", "paper", "K (paper)", "plan µs (paper)")
    return "\n".join(_table(cols, rows))


def command_line(rows: Sequence[Row], opts: TableOptions) -> str:
    """The ``graspgmm table`` command that reproduces ``opts`` on ``rows``."""
    args = ["graspgmm table --out DIR", f"--rows {','.join(r.name for r in rows)}"]
    defaults = TableOptions()
    flags = {
        "queries": "--queries",
        "starts": "--starts",
        "candidates": "--candidates",
        "candidates_scale": "--candidates-scale",
        "components": "--components",
        "success_queries": "--success-queries",
        "landing_queries": "--landing-queries",
        "lift_prune_queries": "--lift-prune-queries",
        "lift_min_hold": "--lift-min-hold",
        "lift_rounds": "--lift-rounds",
        "k_step": "--k-step",
        "encoding": "--encoding",
        "seed": "--seed",
        "sigma": "--sigma",
        "lift_queries": "--lift-queries",
        "trust_samples": "--trust-samples",
    }
    for key, flag in flags.items():
        value = getattr(opts, key)
        if value != getattr(defaults, key):
            args.append(f"{flag} {value:g}" if isinstance(value, float) else f"{flag} {value}")
    if tuple(opts.k_range) != tuple(defaults.k_range):
        args.append(f"--k-range {opts.k_range[0]}:{opts.k_range[1]}")
    if opts.validated_baseline:
        args.append("--validated-baseline")
    args.append(f"--workers {opts.workers}")
    return " ".join(args)


def render_page(results: Sequence[RowResult], opts: TableOptions) -> str:
    """The whole results page: the package's template with the run's command, settings,
    tables and comparison with the paper."""
    template = resources.files("graspgmm.table").joinpath("results_template.md").read_text()
    page = docs_page([r.row for r in results])
    paper = (
        "## Against the paper\n\n" + _render_paper(results) + "\n\n" if page is TABLE_I_PAGE else ""
    )
    fields = {
        "title": page.title,
        "command": command_line([r.row for r in results], opts) + " --write-docs",
        "settings": _settings(results, opts),
        "table": render_tables(results, opts),
        "paper": paper,
    }
    text = template
    for key, value in fields.items():
        text = text.replace("{" + key + "}", value)
    return text


def render_readme(results: Sequence[RowResult], opts: TableOptions) -> str:
    """The README's result table: success with the check on, the paper's (on Table I's page),
    and the lift rate, one column per row."""
    recs = table_records(results)
    page = docs_page([r.row for r in results])
    labels = [r.row.label for r in results]
    cols = ["", *[f"{rec['robot']}/{rec['object']}" for rec in recs]]
    if page is HANDS_PAGE:
        cols = ["", *labels]
    rows = [
        ["graspgmm", *[_pct(rec["success_checked"]) for rec in recs]],
        [
            "paper (Table I)",
            *["" if rec["paper_success"] is None else _pct0(rec["paper_success"]) for rec in recs],
        ],
        [
            "lift test, planner (nearest stored grasp)",
            *[
                f"{_pct0(rec['lift_rate_checked'])} ({_pct0(rec['baseline_lift_rate'])})"
                for rec in recs
            ],
        ],
    ]
    if page is HANDS_PAGE:
        del rows[1]
    lift = min(opts.lift_queries, opts.queries)
    lines = [
        "Success (PyBullet: force-closure, within joint limits, no penetration beyond 1 mm), "
        f"planner with the check on (`graspgmm table`, [docs/{page.file}](docs/{page.file}); "
        f"every row at {opts.queries:,} queries, lift test on the first {lift}):",
        "",
        *_table(cols, rows),
    ]
    # Table I's sentence is the Barrett's (the iCub's superquadric grasps are not robust
    # grasps by design); the other hands' page has one per hand.
    hand_of = [label.split("/")[0] for label in labels]
    hands = ["barrett"] if page is TABLE_I_PAGE else list(dict.fromkeys(hand_of))
    spans = []
    for hand in hands:
        mine = [rec for rec, h in zip(recs, hand_of, strict=True) if h == hand]
        robust = [x for x in (rec["robust_success_checked"] for rec in mine) if x is not None]
        base = [x for x in (rec["baseline_robust_success"] for rec in mine) if x is not None]
        if robust and base:
            name = {"barrett": "Barrett", "panda": "Panda", "pr2": "PR2"}.get(hand, hand)
            spans.append(
                f"{_pct(min(robust))}–{_pct(max(robust))} of its {name} grasps, against "
                f"{_pct(min(base))}–{_pct(max(base))}"
            )
    if spans:
        lines += [
            "",
            "Under 5 mm / 3° of object-pose noise the planner keeps "
            + "; ".join(spans)
            + " for replaying the nearest training grasp.",
        ]
    return "\n".join(lines)


def _markers(doc: Path, text: str, begin: str, end: str) -> tuple[int, int]:
    b, e = text.find(begin), text.find(end)
    if b < 0 or e < b or text.count(begin) > 1 or text.count(end) > 1:
        raise TableError(f"{doc}: need exactly one {begin} before exactly one {end}")
    return b, e


def check_markers(doc: Path, begin: str, end: str) -> None:
    """Raise :class:`TableError` unless :func:`splice` can splice into ``doc`` (checked before a
    long run)."""
    _markers(doc, doc.read_text(), begin, end)


def splice(doc: Path, section: str, begin: str = README_BEGIN, end: str = README_END) -> None:
    """Put ``section`` between the markers ``begin`` and ``end`` of ``doc``.

    The rest of the file is kept byte for byte.

    Raises
    ------
    TableError
        Unless the file holds exactly one ``begin`` before exactly one ``end``.
    """
    text = doc.read_text()
    b, e = _markers(doc, text, begin, end)
    new = text[:b] + f"{begin}\n{section.rstrip()}\n" + text[e:]
    tmp = doc.with_name(f".{doc.name}.{os.getpid()}.tmp")
    tmp.write_text(new)
    os.replace(tmp, doc)
