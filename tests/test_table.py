"""``graspgmm table``: one cheap row end to end, resume, damaged intermediates, docs markers."""

from __future__ import annotations

import csv
import inspect
import json
from pathlib import Path

import pytest

from graspgmm import cli, table

ROW = "barrett_cylinder"
# A tiny run: ~80 training grasps, K from {2, 3} by success on 10 queries, 20 queries.
TINY = [
    "--rows", ROW, "--candidates", "200", "--queries", "20", "--components", "success",
    "--k-range", "2:3", "--k-step", "1", "--success-queries", "10", "--lift-queries", "0",
    "--landing-queries", "20", "--lift-prune-queries", "10", "--workers", "1", "--no-progress",
]  # fmt: skip


def _opts(graspit_dir: Path) -> table.TableOptions:
    return table.TableOptions(
        queries=20,
        candidates=200,
        components="success",
        success_queries=10,
        landing_queries=20,
        lift_prune_queries=10,
        k_range=(2, 3),
        k_step=1,
        lift_queries=0,
        workers=1,
        graspit_dir=graspit_dir,
        progress=False,
    )


def _md_tables(text: str) -> list[list[list[str]]]:
    """Markdown tables of ``text`` as lists of rows of cells."""
    tables, cur = [], []
    for line in text.splitlines():
        if line.startswith("|"):
            cur.append([c.strip() for c in line.strip().strip("|").split("|")])
        elif cur:
            tables.append(cur)
            cur = []
    if cur:
        tables.append(cur)
    return tables


def _outputs(out: Path) -> list[Path]:
    return [
        out / "data" / f"{ROW}.npz",
        out / "models" / f"{ROW}.json",
        out / "eval" / f"{ROW}.json",
    ]


def test_table_end_to_end_resume_and_damage(tmp_path, capsys, monkeypatch):
    out = tmp_path / "run"
    doc = tmp_path / "results.md"
    doc.write_text(
        "# Results\n\nhand-written before\n\n"
        f"{table.BEGIN_MARKER}\nold table\n{table.END_MARKER}\n\nhand-written after\n"
    )
    # Start from an evaluate() without issue 7's check_geometry (whatever the installed one
    # has): the check-on step must appear later without redoing anything.
    import graspgmm.evaluation as evaluation

    orig, calls = evaluation.evaluate, []
    native = "check_geometry" in inspect.signature(orig).parameters

    def without_check(model_path, **kwargs):
        return orig(model_path, **kwargs, **({"check_geometry": False} if native else {}))

    def with_check(model_path, *, check_geometry=False, **kwargs):
        calls.append(check_geometry)
        return orig(model_path, **kwargs, **({"check_geometry": check_geometry} if native else {}))

    monkeypatch.setattr(evaluation, "evaluate", without_check)
    argv = ["table", "--out", str(out), *TINY, "--write-docs", "--docs", str(doc)]
    assert cli.main([*argv, "--graspit-dir", str(tmp_path / "nowhere")]) == 0
    assert f"{ROW}: success" in capsys.readouterr().out

    for p in _outputs(out):
        assert p.is_file(), p
    for step in ("generate", "fit", "evaluate"):
        assert (out / "state" / f"{ROW}.{step}.json").is_file()
    summary = json.loads((out / "eval" / f"{ROW}.json").read_text())
    assert summary["queries"] == 20 and summary["hand"] == "barrett"
    assert summary["components"] in (1, 2, 3)
    assert summary["core_batch_plan_us"] > 0
    fit = json.loads((out / "state" / f"{ROW}.fit.json").read_text())
    assert fit["inputs"]["landing_queries"] == 20 and fit["inputs"]["success_rule"] == 5
    model = json.loads((out / "models" / f"{ROW}.json").read_text())
    rounds = model["metadata"]["components_landing"]["rounds"]
    assert fit["fit"]["landing"] == rounds and rounds[0]["components"] >= summary["components"]
    lifted = model["metadata"]["components_lift"]
    assert fit["inputs"]["lift_prune_queries"] == 10 and lifted["queries"] == 10
    assert fit["fit"]["lift_pruning"] == lifted["rounds"]
    assert fit["fit"].get("sigma_pruned") == model["metadata"].get("sigma_pruned")
    assert fit["fit"]["sigma"] == model["metadata"]["planner_sigma"]
    assert lifted["rounds"][0]["components"] == summary["components"] + len(
        lifted["rounds"][0]["dropped"]
    )

    md = (out / "results.md").read_text()
    first, extra = _md_tables(md)[:2]
    assert first[0] == list(table.MD_COLUMNS)
    assert extra[0] == list(table.MD_EXTRA_COLUMNS)
    assert first[2][0] == ROW and len(first[2]) == len(table.MD_COLUMNS)
    assert extra[2][0] == ROW and len(extra[2]) == len(table.MD_EXTRA_COLUMNS)
    assert first[2][4] == str(summary["components"])
    assert first[2][5] == f"{100 * summary['success_rate']:.1f}%"
    assert f"graspgmm table --out DIR --rows {ROW} --queries 20 --candidates 200" in md

    with open(out / "table.csv", newline="") as f:
        rows = list(csv.DictReader(f))
    assert [r["row"] for r in rows] == [ROW]
    assert float(rows[0]["success"]) == pytest.approx(summary["success_rate"])
    data = json.loads((out / "table.json").read_text())
    assert data["rows"][0]["training_size"] == summary["training_size"]
    assert data["settings"]["queries"] == 20

    text = doc.read_text()
    assert text.startswith("# Results\n\nhand-written before\n\n" + table.BEGIN_MARKER)
    assert text.endswith(table.END_MARKER + "\n\nhand-written after\n")
    assert "old table" not in text and "| " + ROW + " |" in text

    # A second run does no work: every step skipped, no output rewritten.
    mtimes = {p: p.stat().st_mtime_ns for p in _outputs(out)}
    opts = _opts(tmp_path / "nowhere")
    res = table.build_table(out, table.resolve_rows(ROW), opts)
    assert [log.status for log in res[0].logs] == ["skipped"] * 3
    assert {p: p.stat().st_mtime_ns for p in _outputs(out)} == mtimes
    assert res[0].summary["success_rate"] == summary["success_rate"]

    # A damaged model is refitted (deterministically: the same file), so its evaluation stays.
    model = out / "models" / f"{ROW}.json"
    good = model.read_bytes()
    model.write_text("{ not json")
    res = table.build_table(out, table.resolve_rows(ROW), opts)
    assert [log.status for log in res[0].logs] == ["skipped", "redone", "skipped"]
    assert "damaged" in res[0].logs[1].note
    assert model.read_bytes() == good

    # A damaged evaluation is redone; a truncated dataset is regenerated (same bytes, so
    # the fit after it is skipped).
    (out / "eval" / f"{ROW}.json").write_text("[]")
    data_file = out / "data" / f"{ROW}.npz"
    good = data_file.read_bytes()
    data_file.write_bytes(good[:100])
    res = table.build_table(out, table.resolve_rows(ROW), opts)
    assert [log.status for log in res[0].logs] == ["redone", "skipped", "redone"]
    assert data_file.read_bytes() == good
    assert res[0].summary["success_rate"] == summary["success_rate"]

    # Other settings: the evaluation alone reruns.
    opts.queries = 10
    res = table.build_table(out, table.resolve_rows(ROW), opts)
    assert [log.status for log in res[0].logs] == ["skipped", "skipped", "redone"]
    assert res[0].summary["queries"] == 10

    # Once evaluate() takes check_geometry (issue 7), a rerun adds the check-on evaluation
    # and redoes nothing else.
    monkeypatch.setattr(evaluation, "evaluate", with_check)
    res = table.build_table(out, table.resolve_rows(ROW), opts)
    assert [log.status for log in res[0].logs] == ["skipped"] * 3 + ["ran"]
    assert calls == [True]
    assert (out / "eval" / f"{ROW}.checked.json").is_file()
    table.write_outputs(out, res, opts)
    extra = _md_tables((out / "results.md").read_text())[1]
    assert "–" not in extra[2][1]  # success with the check off / on, both filled

    # --report-only runs nothing: with other settings the row is reported as not run.
    opts.report_only, opts.queries = True, 11
    res = table.build_table(out, table.resolve_rows(ROW), opts)
    assert res[0].summary is None and "not run (--report-only)" in res[0].note
    assert not (out / "state" / f"{ROW}.evaluate.json").read_text().count('"queries": 11')


def test_unavailable_rows_are_noted_without_work(tmp_path, monkeypatch):
    monkeypatch.setattr(table, "_icub_available", lambda: (False, "cyipopt is not installed"))
    rows = table.resolve_rows("icub_cylinder,graspit_shoe")
    res = table.build_table(tmp_path, rows, _opts(tmp_path / "missing"))
    assert [r.summary for r in res] == [None, None]
    assert "cyipopt" in res[0].note and "GraspIt!" in res[1].note
    assert all(log.status == "unavailable" for r in res for log in r.logs)
    assert not list((tmp_path / "data").iterdir())
    table.write_outputs(tmp_path, res, _opts(tmp_path / "missing"))
    md = (tmp_path / "results.md").read_text()
    assert "`icub_cylinder`: iCub rows need cyipopt/Ipopt" in md
    assert "(90%)" in md  # the paper's iCub cylinder success beside our empty cell


def test_the_lift_column_carries_the_interval_of_the_checked_rate(tmp_path):
    # An evaluation written before summaries had lift_rate_ci95: the table recomputes it from
    # the rate and its queries (89 of 100: Wilson 81.4-93.7%).
    from graspgmm.evaluation.stats import rate_interval

    (row,) = table.resolve_rows("icub_cylinder")
    res = table.RowResult(
        row,
        summary={"lift_rate": 0.92, "lift_queries": 100, "queries": 3000},
        checked={"lift_rate": 0.89, "lift_queries": 100},
    )
    (rec,) = table.table_records([res])
    assert [rec["lift_rate_checked_ci95_low"], rec["lift_rate_checked_ci95_high"]] == (
        rate_interval(89, 100)
    )
    md = table.render_markdown([res], _opts(tmp_path), check_supported=True)
    extra = _md_tables(md)[1]
    col = list(table.MD_EXTRA_COLUMNS).index("lift rate, off / on (95% interval of on)")
    assert extra[2][col] == "92.0% / 89.0% (81–94%)"
    (none,) = table.table_records([table.RowResult(row, summary={}, checked={})])
    assert none["lift_rate_checked_ci95_low"] is None


def test_resolve_rows():
    names = [r.name for r in table.resolve_rows("table")]
    assert names == [
        "icub_cylinder",
        "icub_cuboid",
        "barrett_ashtray",
        "barrett_shoe",
        "barrett_joystick",
        "barrett_airplane",
    ]
    assert [r.name for r in table.resolve_rows("graspit,barrett_shoe")] == [
        "barrett_shoe",
        "graspit_ashtray",
        "graspit_shoe",
        "graspit_airplane",
    ]
    assert len(table.resolve_rows("all")) == 9
    with pytest.raises(table.TableError, match="unknown row"):
        table.resolve_rows("barrett_teapot")
    assert table.resolve_rows("barrett_sphere")[0].size == table.DEFAULT_CANDIDATES


def test_splice_docs(tmp_path):
    doc = tmp_path / "r.md"
    doc.write_text("# R\n\nkeep\n")
    table.splice_docs(doc, "## T\n\nnew\n")
    assert (
        doc.read_text() == f"# R\n\nkeep\n\n{table.BEGIN_MARKER}\n## T\n\nnew\n{table.END_MARKER}\n"
    )
    table.splice_docs(doc, "## T2\n")
    assert doc.read_text() == f"# R\n\nkeep\n\n{table.BEGIN_MARKER}\n## T2\n{table.END_MARKER}\n"
    doc.write_text(f"x\n{table.END_MARKER}\n{table.BEGIN_MARKER}\n")
    with pytest.raises(table.TableError, match="exactly one"):
        table.splice_docs(doc, "s")


def test_rerun_forces_a_step_and_the_steps_after_it(tmp_path, monkeypatch, capsys):
    # The steps' work is faked (files with fixed contents): this tests the bookkeeping only.
    calls = []

    def fake_generate(row, source, size, out, opts):
        calls.append("generate")
        out.write_bytes(b"dataset")
        return [0] * 3

    def fake_fit(data, out, opts):
        calls.append("fit")
        out.write_text("{}")
        return {"k": 2, "rule": "explicit"}

    def fake_evaluate(model, data, out, opts, check):
        calls.append("evaluate_checked" if check else "evaluate")
        table._write_json(out, {"success_rate": 0.5, "check_geometry": bool(check)})
        return {}

    monkeypatch.setattr(table, "_generate", fake_generate)
    monkeypatch.setattr(table, "_fit", fake_fit)
    monkeypatch.setattr(table, "_evaluate", fake_evaluate)
    monkeypatch.setattr(table, "_evaluate_supports_check", lambda: True)
    rows, opts = table.resolve_rows(ROW), _opts(tmp_path / "nowhere")

    def run(*rerun):
        calls.clear()
        opts.rerun = tuple(rerun)
        res = table.build_table(tmp_path, rows, opts)
        return [log.status for log in res[0].logs], list(calls), res[0].logs

    assert run()[:2] == (["ran"] * 4, list(table.STEPS))
    manifest = json.loads((tmp_path / "state" / f"{ROW}.evaluate_checked.json").read_text())
    assert "code_commit" in manifest
    # Without --rerun, a changed code base changes no input: everything is skipped.
    assert run()[:2] == (["skipped"] * 4, [])
    status, done, logs = run("evaluate_checked")
    assert (status, done) == (["skipped"] * 3 + ["redone"], ["evaluate_checked"])
    assert logs[3].note == "forced (--rerun)"
    assert run("evaluate")[:2] == (
        ["skipped", "skipped", "redone", "redone"],
        ["evaluate", "evaluate_checked"],
    )
    assert run("fit")[:2] == (["skipped"] + ["redone"] * 3, list(table.STEPS[1:]))
    # A forced generation starts over, even with parts of the same settings lying around.
    parts = tmp_path / "data" / f"{ROW}.npz.parts"
    parts.mkdir()
    assert run("generate")[:2] == (["redone"] * 4, list(table.STEPS))
    assert not parts.exists()
    assert run("fit", "evaluate")[1] == list(table.STEPS[1:])  # the earliest one counts

    opts.rerun, opts.report_only = ("evaluate",), True
    with pytest.raises(table.TableError, match="choose one"):
        table.build_table(tmp_path, rows, opts)

    parser = cli.build_parser()
    args = parser.parse_args(["table", "--rerun", "evaluate,evaluate_checked"])
    assert table.options_from_args(args).rerun == ("evaluate", "evaluate_checked")
    assert parser.parse_args(["table"]).rerun == ()
    with pytest.raises(SystemExit):
        parser.parse_args(["table", "--rerun", "evaluation"])
    assert "expected steps among generate, fit, evaluate" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        parser.parse_args(["table", "--help"])
    assert "--rerun STEP" in capsys.readouterr().out


def _fake_steps(monkeypatch, option: str) -> list:
    """Fake every step's work; the fits record ``opts.<option>`` in the returned list. For
    tests of which manifests an option invalidates."""
    monkeypatch.setattr(table, "_generate", lambda row, s, n, out, o: [out.write_bytes(b"d")])
    seen: list = []

    def fake_fit(data, out, opts):
        seen.append(getattr(opts, option))
        out.write_text(json.dumps({option: seen[-1]}))
        return {"k": 2, "rule": "explicit"}

    monkeypatch.setattr(table, "_fit", fake_fit)
    monkeypatch.setattr(table, "_evaluate", lambda m, d, out, o, c: table._write_json(out, {}))
    monkeypatch.setattr(table, "_evaluate_supports_check", lambda: True)
    return seen


def test_lift_pruning_is_a_fit_input_only_when_on(tmp_path, monkeypatch):
    seen = _fake_steps(monkeypatch, "lift_prune_queries")
    rows, opts = table.resolve_rows(ROW), _opts(tmp_path / "nowhere")
    opts.lift_prune_queries = 0
    table.build_table(tmp_path, rows, opts)
    manifest = tmp_path / "state" / f"{ROW}.fit.json"
    assert "lift_prune_queries" not in json.loads(manifest.read_text())["inputs"]
    redone = ["skipped", "redone", "redone", "redone"]
    for n, default in ((40, 40), (None, table.DEFAULT_LIFT_PRUNE_QUERIES["barrett"])):
        opts.lift_prune_queries = n
        res = table.build_table(tmp_path, rows, opts)
        assert [log.status for log in res[0].logs] == redone
        assert json.loads(manifest.read_text())["inputs"]["lift_prune_queries"] == default
    assert seen == [0, 40, 600]
    icub = table.resolve_rows("icub_cylinder")[0]
    assert opts.lift_prune_for(icub) == 200 and opts.lift_prune_for(rows[0]) == 600
    opts.components = "auto"
    assert opts.lift_prune_for(rows[0]) == 0
    opts.components, opts.lift_prune_queries = "success", 40
    assert "--lift-prune-queries 40" in table.command_line(rows, opts)
    args = cli.build_parser().parse_args(["table", "--lift-prune-queries", "40"])
    assert table.options_from_args(args).lift_prune_queries == 40
    args = cli.build_parser().parse_args(["fit", "d.npz", "--out", "m.json"])
    assert args.lift_prune_queries is None  # the hand's default, as in the table


@pytest.mark.parametrize(
    ("option", "first", "other", "icub", "bad"),
    [("lift_min_hold", 0.5, 0.8, 0.75, "1.5"), ("lift_rounds", 1, 3, 2, "0")],
)
def test_a_lift_option_is_a_fit_input_only_when_not_the_first(
    tmp_path, monkeypatch, option, first, other, icub, bad
):
    # Fits made before the option existed (all at its first value: the bar 0.5, one round)
    # stay valid; another value redoes them.
    seen = _fake_steps(monkeypatch, option)
    rows, opts = table.resolve_rows(ROW), _opts(tmp_path / "nowhere")
    opts.lift_prune_queries = 10
    manifest = tmp_path / "state" / f"{ROW}.fit.json"
    table.build_table(tmp_path, rows, opts)
    inputs = json.loads(manifest.read_text())["inputs"]
    assert option not in inputs
    assert inputs["lift_world"] == "fresh per test"  # the fit lift-tests grasps
    setattr(opts, option, first)  # the Barrett hand's own value, given: nothing to redo
    res = table.build_table(tmp_path, rows, opts)
    assert [log.status for log in res[0].logs] == ["skipped"] * 4
    setattr(opts, option, other)
    res = table.build_table(tmp_path, rows, opts)
    assert [log.status for log in res[0].logs] == ["skipped", "redone", "redone", "redone"]
    assert json.loads(manifest.read_text())["inputs"][option] == other
    assert seen == [first, other]  # the hand's value is resolved before the fit
    resolve = getattr(opts, f"{option}_for")
    setattr(opts, option, None)
    assert resolve(table.resolve_rows("icub_cuboid")[0]) == icub and resolve(rows[0]) == first
    setattr(opts, option, other)
    flag = "--" + option.replace("_", "-")
    assert f"{flag} {other}" in table.command_line(rows, opts)
    args = cli.build_parser().parse_args(["table", flag, str(other)])
    assert getattr(table.options_from_args(args), option) == other
    assert getattr(cli.build_parser().parse_args(["table"]), option) is None
    with pytest.raises(SystemExit):
        cli.build_parser().parse_args(["table", flag, bad])


def test_the_icub_rows_record_their_contact_geometry():
    # The iCub rows' steps record the convex contact geometry, the Barrett rows' nothing new.
    icub, barrett = table.resolve_rows("icub_cuboid")[0], table.resolve_rows(ROW)[0]
    assert table._contact_geometry(icub) == {
        "object_collision": "convex",
        "convex_bound_tolerance": 1e-4,
        "lift_body_tolerance": 1e-4,
    }
    assert table._contact_geometry(barrett) == {}
