"""``graspgmm table``: one cheap row end to end, resume, damaged intermediates, the docs it
writes, old manifests refused."""

from __future__ import annotations

import csv
import json
from pathlib import Path

import pytest

from graspgmm import cli, pipeline, table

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


def test_table_end_to_end_resume_and_damage(tmp_path, capsys):
    out = tmp_path / "run"
    doc = tmp_path / "results.md"
    doc.write_text("stale page, replaced whole\n")
    readme = tmp_path / "README.md"
    readme.write_text(
        f"# R\n\nbefore\n\n{table.README_BEGIN}\nold table\n{table.README_END}\n\nafter\n"
    )
    argv = ["table", "--out", str(out), *TINY, "--write-docs", "--docs", str(doc)]
    argv += ["--readme", str(readme), "--graspit-dir", str(tmp_path / "nowhere")]
    assert cli.main(argv) == 0
    assert f"{ROW}: success" in capsys.readouterr().out

    for p in _outputs(out):
        assert p.is_file(), p
    for step in table.STEPS:
        manifest = json.loads((out / "state" / f"{ROW}.{step}.json").read_text())
        assert manifest["version"] == table.MANIFEST_VERSION
    summary = json.loads((out / "eval" / f"{ROW}.json").read_text())
    checked = json.loads((out / "eval" / f"{ROW}.checked.json").read_text())
    assert summary["queries"] == 20 and summary["hand"] == "barrett"
    assert summary["check_geometry"] is False and checked["check_geometry"] is True
    assert summary["components"] in (1, 2, 3)
    assert summary["core_batch_plan_us"] > 0
    fit = json.loads((out / "state" / f"{ROW}.fit.json").read_text())
    assert fit["inputs"]["landing_queries"] == 20
    model = json.loads((out / "models" / f"{ROW}.json").read_text())
    rounds = model["metadata"]["components_landing"]["rounds"]
    assert fit["fit"]["landing"] == rounds and rounds[0]["components"] >= summary["components"]
    lifted = model["metadata"]["components_lift"]
    assert fit["inputs"]["lift_prune_queries"] == 10 and lifted["queries"] == 10
    assert fit["fit"]["lift_pruning"] == lifted["rounds"]
    assert fit["fit"].get("sigma_pruned") == model["metadata"].get("sigma_pruned")
    assert fit["fit"]["sigma"] == model["metadata"]["planner_sigma"]
    # The fit's profile: each phase that ran, their sum within the step's wall time.
    phases = fit["fit"]["seconds_by_phase"]
    assert {"sweep", "k_success", "k_sigma", "landing", "lift"} <= set(phases)
    assert all(v >= 0 for v in phases.values()) and sum(phases.values()) <= fit["seconds"]
    assert "seconds_by_phase" not in json.dumps(model["metadata"])
    assert lifted["rounds"][0]["components"] == summary["components"] + len(
        lifted["rounds"][0]["dropped"]
    )

    # The page is the package's template, filled whole from this run.
    md = (out / "results.md").read_text()
    assert doc.read_text() == md
    assert md.startswith("# Results: Table I\n") and "stale" not in md
    assert not any(f"{{{key}}}" in md for key in ("command", "settings", "table", "paper"))
    first, extra = _md_tables(md)[:2]
    assert first[0] == list(table.MD_COLUMNS)
    assert extra[0] == list(table.MD_EXTRA_COLUMNS)
    assert first[2][0] == ROW and len(first[2]) == len(table.MD_COLUMNS)
    assert extra[2][0] == ROW and len(extra[2]) == len(table.MD_EXTRA_COLUMNS)
    assert first[2][4] == str(summary["components"])
    assert first[2][5] == f"{100 * summary['success_rate']:.1f}%"
    assert "–" not in extra[2][1]  # success with the check off / on, both filled
    close = _md_tables(md)[2]
    assert close[0] == list(table.MD_CLOSENESS_COLUMNS) and close[2][0] == ROW
    v, bv = checked["variety"], checked["baseline"]["variety"]
    assert close[2][4] == f"{v['distinct_grasps']} ({bv['distinct_grasps']})"
    assert f"graspgmm table --out DIR --rows {ROW} --queries 20 --candidates 200" in md

    # The README's table comes from the same run, between its markers; the rest is kept.
    text = readme.read_text()
    assert text.startswith(f"# R\n\nbefore\n\n{table.README_BEGIN}\n")
    assert text.endswith(f"{table.README_END}\n\nafter\n") and "old table" not in text
    ((head, _, cells, *_),) = _md_tables(text)
    assert head[1] == "barrett/cylinder"
    assert cells == ["graspgmm", f"{100 * checked['success_rate']:.1f}%"]

    with open(out / "table.csv", newline="") as f:
        rows = list(csv.DictReader(f))
    assert [r["row"] for r in rows] == [ROW]
    assert float(rows[0]["success"]) == pytest.approx(summary["success_rate"])
    data = json.loads((out / "table.json").read_text())
    assert data["rows"][0]["training_size"] == summary["training_size"]
    assert data["settings"]["queries"] == 20

    # A second run does no work: every step skipped, no output rewritten.
    mtimes = {p: p.stat().st_mtime_ns for p in _outputs(out)}
    opts = _opts(tmp_path / "nowhere")
    res = table.build_table(out, table.resolve_rows(ROW), opts)
    assert [log.status for log in res[0].logs] == ["skipped"] * 4
    assert {p: p.stat().st_mtime_ns for p in _outputs(out)} == mtimes
    assert res[0].summary["success_rate"] == summary["success_rate"]

    # A damaged model is refitted (deterministically: the same file), so its evaluations stay.
    model = out / "models" / f"{ROW}.json"
    good = model.read_bytes()
    model.write_text("{ not json")
    res = table.build_table(out, table.resolve_rows(ROW), opts)
    assert [log.status for log in res[0].logs] == ["skipped", "redone", "skipped", "skipped"]
    assert "damaged" in res[0].logs[1].note
    assert model.read_bytes() == good

    # A damaged evaluation is redone; a truncated dataset is regenerated (same bytes, so
    # the fit after it is skipped).
    (out / "eval" / f"{ROW}.json").write_text("[]")
    data_file = out / "data" / f"{ROW}.npz"
    good = data_file.read_bytes()
    data_file.write_bytes(good[:100])
    res = table.build_table(out, table.resolve_rows(ROW), opts)
    assert [log.status for log in res[0].logs] == ["redone", "skipped", "redone", "skipped"]
    assert data_file.read_bytes() == good
    assert res[0].summary["success_rate"] == summary["success_rate"]

    # Other settings: the evaluations alone rerun.
    opts.queries = 10
    res = table.build_table(out, table.resolve_rows(ROW), opts)
    assert [log.status for log in res[0].logs] == ["skipped", "skipped", "redone", "redone"]
    assert res[0].summary["queries"] == 10

    # --report-only runs nothing: with other settings the row is reported as not run.
    opts.report_only, opts.queries = True, 11
    res = table.build_table(out, table.resolve_rows(ROW), opts)
    assert res[0].summary is None and "not run (--report-only)" in res[0].note
    assert not (out / "state" / f"{ROW}.evaluate.json").read_text().count('"queries": 11')


def test_unavailable_rows_are_noted_without_work(tmp_path, monkeypatch):
    from graspgmm.table import run

    monkeypatch.setattr(run, "icub_available", lambda: (False, "cyipopt is not installed"))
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
    (row,) = table.resolve_rows("icub_cylinder")
    res = table.RowResult(
        row,
        summary={"lift_rate": 0.92, "lift_queries": 100, "queries": 3000},
        checked={"lift_rate": 0.89, "lift_queries": 100, "lift_rate_ci95": [0.814, 0.937]},
    )
    (rec,) = table.table_records([res])
    assert [rec["lift_rate_checked_ci95_low"], rec["lift_rate_checked_ci95_high"]] == [
        0.814,
        0.937,
    ]
    extra = _md_tables(table.render_tables([res], _opts(tmp_path)))[1]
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
    assert len(table.resolve_rows("all")) == 9 + 14  # Table I, GraspIt!, both grippers
    with pytest.raises(table.TableError, match="unknown row"):
        table.resolve_rows("barrett_teapot")
    assert table.resolve_rows("barrett_sphere")[0].size == table.DEFAULT_CANDIDATES


def test_splice(tmp_path):
    doc = tmp_path / "README.md"
    doc.write_text(f"# R\n\n{table.README_BEGIN}\nold\n{table.README_END}\n\nkeep\n")
    table.splice(doc, "| new |\n")
    assert doc.read_text() == (
        f"# R\n\n{table.README_BEGIN}\n| new |\n{table.README_END}\n\nkeep\n"
    )
    for text in ("no markers\n", f"x\n{table.README_END}\n{table.README_BEGIN}\n"):
        doc.write_text(text)
        with pytest.raises(table.TableError, match="exactly one"):
            table.splice(doc, "s")
        assert doc.read_text() == text


def _gripper_result(name: str, robust: float, base: float) -> table.RowResult:
    (row,) = table.resolve_rows(name)
    summary = {"success_rate": 0.9, "queries": 20, "baseline": {"robust_success_rate": base}}
    checked = {"success_rate": 0.95, "lift_rate": 0.9, "robust_success_rate": robust}
    return table.RowResult(row, summary=summary, checked=checked)


def test_a_run_without_table_i_rows_writes_the_other_hands_page(tmp_path):
    results = [
        _gripper_result("panda_shoe", 0.5, 0.1),
        _gripper_result("pr2_ashtray", 0.8, 0.2),
        _gripper_result("pr2_graspit_shoe", 0.6, 0.3),
    ]
    assert table.docs_page([r.row for r in results]) is table.HANDS_PAGE
    assert table.docs_page(table.resolve_rows("barrett_shoe,panda_shoe")) is table.TABLE_I_PAGE
    assert table.docs_page(table.resolve_rows("barrett_cylinder")) is table.TABLE_I_PAGE
    page = table.render_page(results, _opts(tmp_path))
    assert page.startswith("# Results: Hands beyond the paper\n")
    assert "## Hands beyond the paper\n" in page and "## Against the paper" not in page
    assert "No row is in the paper." in page and "Our value first" not in page
    assert "{" not in page.replace("{title}", "")  # every field filled
    readme = table.render_readme(results, _opts(tmp_path))
    assert "[docs/results-hands.md](docs/results-hands.md)" in readme
    ((head, _, success, lift),) = _md_tables(readme)
    assert head == ["", "panda/shoe", "pr2/ashtray", "pr2/shoe (GraspIt!)"]
    assert success == ["graspgmm", "95.0%", "95.0%", "95.0%"]
    assert lift[0].startswith("lift test")  # no row of the paper's figures
    assert "50.0%–50.0% of its Panda grasps, against 10.0%–10.0%; " in readme
    assert "60.0%–80.0% of its PR2 grasps, against 20.0%–30.0% for replaying" in readme
    # Table I's page keeps its comparison with the paper.
    (icub,) = table.resolve_rows("icub_cylinder")
    mixed = table.render_page([table.RowResult(icub, summary={}, checked={})], _opts(tmp_path))
    assert mixed.startswith("# Results: Table I\n") and "## Against the paper\n" in mixed


def test_write_docs_checks_the_pages_readme_markers_before_any_row(tmp_path, capsys):
    readme = tmp_path / "README.md"
    readme.write_text(f"# R\n\n{table.README_BEGIN}\nold\n{table.README_END}\n")
    argv = ["table", "--out", str(tmp_path / "run"), "--rows", "pr2_shoe", "--write-docs"]
    argv += ["--docs", str(tmp_path / "page.md"), "--readme", str(readme), "--no-progress"]
    assert cli.main(argv) == 2
    err = capsys.readouterr().err.strip()
    assert "<!-- hands:begin -->" in err and len(err.splitlines()) == 1
    assert not (tmp_path / "run" / "data").exists()


def _fake_steps(monkeypatch) -> list:
    """Fake the steps' work (files with fixed contents), recording each call: for tests of the
    bookkeeping only."""
    calls: list = []

    class Dataset(list):
        pass

    def fake_generate(spec, size, out, seed, workers, *, desc):
        calls.append(("generate", None))
        out.write_bytes(b"dataset")
        return Dataset([0] * 3)

    def fake_fit(data, out, settings):
        calls.append(("fit", settings))
        out.write_text(json.dumps(settings.inputs(), sort_keys=True))
        return {"k": 2, "rule": "explicit"}, None

    def fake_evaluate(model, data, out, settings):
        calls.append((settings.step, settings))
        pipeline.write_json(out, {"success_rate": 0.5, "check_geometry": settings.check_geometry})
        return {}

    monkeypatch.setattr(pipeline, "generate", fake_generate)
    monkeypatch.setattr(pipeline, "fit", fake_fit)
    monkeypatch.setattr(pipeline, "evaluate", fake_evaluate)
    return calls


def test_rerun_forces_a_step_and_the_steps_after_it(tmp_path, monkeypatch, capsys):
    calls = _fake_steps(monkeypatch)
    rows, opts = table.resolve_rows(ROW), _opts(tmp_path / "nowhere")

    def run(*rerun):
        calls.clear()
        opts.rerun = tuple(rerun)
        res = table.build_table(tmp_path, rows, opts)
        return [log.status for log in res[0].logs], [c[0] for c in calls], res[0].logs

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


def test_a_manifest_of_the_old_format_is_refused_with_how_to_redo_it(tmp_path, monkeypatch):
    _fake_steps(monkeypatch)
    rows, opts = table.resolve_rows(ROW), _opts(tmp_path / "nowhere")
    table.build_table(tmp_path, rows, opts)
    manifest = tmp_path / "state" / f"{ROW}.generate.json"
    rec = json.loads(manifest.read_text())
    manifest.write_text(json.dumps(dict(rec, version="graspgmm-table-1")))
    with pytest.raises(table.TableError, match=r"--rerun generate, or use a new --out"):
        table.build_table(tmp_path, rows, opts)
    opts.rerun = ("generate",)  # the way out the message names
    res = table.build_table(tmp_path, rows, opts)
    assert [log.status for log in res[0].logs] == ["redone"] * 4
    assert json.loads(manifest.read_text())["version"] == table.MANIFEST_VERSION


def test_the_lift_pruning_settings_are_fit_inputs(tmp_path, monkeypatch):
    calls = _fake_steps(monkeypatch)
    rows, opts = table.resolve_rows(ROW), _opts(tmp_path / "nowhere")
    manifest = tmp_path / "state" / f"{ROW}.fit.json"
    table.build_table(tmp_path, rows, opts)
    inputs = json.loads(manifest.read_text())["inputs"]
    assert (inputs["lift_prune_queries"], inputs["lift_min_hold"], inputs["lift_rounds"]) == (
        10,
        0.5,
        1,
    )
    # The Barrett hand's own values, given: nothing to redo.
    opts.lift_min_hold, opts.lift_rounds = 0.5, 1
    res = table.build_table(tmp_path, rows, opts)
    assert [log.status for log in res[0].logs] == ["skipped"] * 4
    for option, value in (("lift_min_hold", 0.8), ("lift_rounds", 3), ("lift_prune_queries", 0)):
        setattr(opts, option, value)
        calls.clear()
        res = table.build_table(tmp_path, rows, opts)
        assert [log.status for log in res[0].logs] == ["skipped", "redone", "redone", "redone"]
        assert getattr(calls[0][1], option) == value
    # Without the lift pruning its bar and rounds change nothing.
    opts.lift_min_hold = 0.9
    res = table.build_table(tmp_path, rows, opts)
    assert [log.status for log in res[0].logs] == ["skipped"] * 4

    icub = table.resolve_rows("icub_cuboid")[0]
    opts.lift_prune_queries = opts.lift_min_hold = opts.lift_rounds = None
    assert opts.lift_prune_for(icub) == 200 and opts.lift_prune_for(rows[0]) == 600
    assert opts.lift_min_hold_for(icub) == 0.75 and opts.lift_min_hold_for(rows[0]) == 0.5
    assert opts.lift_rounds_for(icub) == 2 and opts.lift_rounds_for(rows[0]) == 1
    opts.components = "auto"
    assert opts.lift_prune_for(rows[0]) == 0
    opts.components, opts.lift_prune_queries = "success", 40
    assert "--lift-prune-queries 40" in table.command_line(rows, opts)
    for flag, value, bad in (
        ("--lift-prune-queries", 40, "-1"),
        ("--lift-min-hold", 0.8, "1.5"),
        ("--lift-rounds", 3, "0"),
    ):
        args = cli.build_parser().parse_args(["table", flag, str(value)])
        assert getattr(table.options_from_args(args), flag[2:].replace("-", "_")) == value
        assert getattr(cli.build_parser().parse_args(["table"]), flag[2:].replace("-", "_")) is None
        with pytest.raises(SystemExit):
            cli.build_parser().parse_args(["table", flag, bad])


def test_the_validated_baseline_gets_its_table_and_keeps_old_manifests_valid(tmp_path):
    from graspgmm.pipeline import EvalSettings

    off, on = EvalSettings(), EvalSettings(validated_baseline=True)
    assert "validated_baseline" not in off.inputs()  # manifests written before stay up to date
    assert on.inputs() == {**off.inputs(), "validated_baseline": True}
    opts = _opts(tmp_path)
    opts.validated_baseline = True
    plain, checked = opts.evaluations()
    assert (plain.validated_baseline, checked.validated_baseline) == (False, True)
    assert "--validated-baseline" in table.command_line(table.resolve_rows("pr2_shoe"), opts)

    (row,) = table.resolve_rows("pr2_shoe")
    motion = {"position_median_m": 0.2, "angle_median_deg": 40.0}
    jump = {"position_median_m": 0.01, "position_p95_m": 0.05, "switch_rate": 0.1}
    v = {
        "validated": 120, "success_rate": 1.0, "robust_success_rate": 0.9, "lift_rate": 0.97,
        "plan_time_core_us": {"p50": 0.8}, "hand_motion": motion, "continuity": jump,
        "variety": {"distinct_grasps": 42},
    }  # fmt: skip
    res = table.RowResult(row, summary={"training_size": 250}, checked={"validated_baseline": v})
    tables = _md_tables(table.render_tables([res], opts))
    head, _, cells = tables[-1]
    assert head == list(table.MD_VALIDATED_COLUMNS)
    assert cells == [
        "pr2_shoe", "120 of 250", "100.0% / 90.0%", "97.0%", "20.0 / 40", "1.0 / 5.0", "42",
        "0.80",
    ]  # fmt: skip
    # Without the option no such table is written.
    plain_res = table.RowResult(row, summary={"training_size": 250}, checked={})
    assert len(_md_tables(table.render_tables([plain_res], opts))) == 2
