"""docs/benchmarks.md, docs/render_speed.md and the campaign planner's rates are the
output of one recorded `make bench` run, and nothing else.

* each page is exactly ``bench/make_doc.py``'s rendering of its template
  (``bench/benchmarks.md.in``, ``bench/render_speed.md.in``) with
  ``bench/results/latest.json``, and ``swarmgen/campaign/bench_rates.py`` is exactly
  what it writes from the same results (a hand edit, or results committed without
  regenerating, fails);
* every figure the template quotes was printed by its script in that run (the
  recorded stdout contains it), and every benchmark that ``bench/run_all.py`` runs
  is in the results and quoted by the doc;
* the templates hold no measured number: decimals outside placeholders and code are
  only the targets and tolerances listed here (render_speed.md.in: no number at all but
  the few named constants), and no table is typed in (tables are quoted by their first
  header cell, so a script may add tables);
* the tooling refuses what it should (a missing figure, a figure not printed).
"""

from __future__ import annotations

import json
import re
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
BENCH = ROOT / "bench"
sys.path.append(str(BENCH))

import make_doc  # noqa: E402
import run_all  # noqa: E402
from benchlib import Report  # noqa: E402

TEMPLATE = (BENCH / "benchmarks.md.in").read_text()
SPEED_TEMPLATE = (BENCH / "render_speed.md.in").read_text()
TEMPLATES = {"benchmarks.md.in": TEMPLATE, "render_speed.md.in": SPEED_TEMPLATE}
RESULTS = json.loads((BENCH / "results" / "latest.json").read_text())
DOC = (ROOT / "docs" / "benchmarks.md").read_text()
SPEED_DOC = (ROOT / "docs" / "render_speed.md").read_text()

# decimals benchmarks.md.in may state itself: targets and tolerances, not measurements
ALLOWED_DECIMALS = {"1.3", "1.5", "0.85", "0.1", "1.15"}  # 1.15: the moving-traffic cost target
# every token with a digit render_speed.md.in states outside placeholders and code: the
# image size, the fit's viewport, the profile's part number, a dtype, job_revisions' base
SPEED_CONSTANTS = {"224", "8", "4", "float32", "45e33f7"}


def _placeholders(text: str) -> list[str]:
    return [m.group(1).strip() for m in make_doc.PLACEHOLDER.finditer(text)]


def _prose(text: str) -> str:
    """The template without placeholders, indented code blocks and inline code."""
    text = make_doc.PLACEHOLDER.sub(" ", text)
    text = "\n".join(line for line in text.splitlines() if not line.startswith("    "))
    return re.sub(r"`[^`]*`", " ", text)


def test_doc_is_the_rendered_template():
    assert make_doc.render(TEMPLATE, RESULTS) == DOC, \
        "docs/benchmarks.md is not generated from the results: run .venv/bin/python bench/make_doc.py"
    assert make_doc.render(SPEED_TEMPLATE, RESULTS, "render_speed.md.in") == SPEED_DOC, \
        "docs/render_speed.md is not generated from the results: run .venv/bin/python bench/make_doc.py"


def test_planner_rates_are_the_recorded_run():
    rates = ROOT / "swarmgen" / "campaign" / "bench_rates.py"
    assert rates.read_text() == make_doc.rates_module(RESULTS), \
        "swarmgen/campaign/bench_rates.py is not generated from the results: run .venv/bin/python bench/make_doc.py"
    from swarmgen.campaign import bench_rates
    figures = RESULTS["benchmarks"]["dataset"]["figures"]
    assert bench_rates.JOB_SECONDS == figures["render.seconds"]["value"]
    assert bench_rates.JOB_FRAMES * bench_rates.JOB_DRONES == figures["render.views"]["value"]
    assert bench_rates.DATE == RESULTS["date"]
    assert [p for p, _ in make_doc.outputs(RESULTS)] == [page for _, page in make_doc.PAGES] + [rates]


def test_make_doc_check_mode(tmp_path):
    out = tmp_path / "b.md"
    out.write_text(DOC)
    template = ["--template", str(BENCH / "benchmarks.md.in")]
    assert make_doc.main([*template, "--out", str(out), "--check"]) == 0
    out.write_text(DOC.replace("| mujoco |", "| mujoco (edited) |", 1))
    assert make_doc.main([*template, "--out", str(out), "--check"]) == 1
    assert make_doc.main(["--check"]) == 0  # every committed output is the recorded run's
    with pytest.raises(SystemExit):
        make_doc.main(["--out", str(out)])  # one page needs its template


def test_results_cover_every_benchmark():
    names = [b[0] for b in run_all.BENCHMARKS]
    assert set(RESULTS["benchmarks"]) == set(names)
    quoted = {p.split(":")[1] if ":" in p else p.split(".")[0] for p in _placeholders(TEMPLATE)}
    for name in names:
        assert name in quoted, f"docs/benchmarks.md quotes nothing of bench/{name}"
    assert RESULTS["mode"] == "default"
    for field in ("cpu", "cores", "memory_gb", "gl", "gpu"):
        assert RESULTS["machine"][field] not in ("", None), field
    assert re.fullmatch(r"\d{4}-\d\d-\d\d \d\d:\d\d UTC", RESULTS["date"])


def test_every_quoted_figure_was_printed_by_its_script():
    n = 0
    for name in _placeholders(TEMPLATE + SPEED_TEMPLATE):
        if ":" in name or name.split(".")[0] not in RESULTS["benchmarks"]:
            continue
        bench, key = name.split(".", 1)
        rec = RESULTS["benchmarks"][bench]
        assert rec["figures"][key]["text"] in rec["stdout"], name
        n += 1
    assert n >= 30
    for bench, rec in RESULTS["benchmarks"].items():  # the whole record, not just what the doc quotes
        for key, fig in rec["figures"].items():
            assert fig["text"] == format(fig["value"], _fmt_of(fig)), (bench, key)
            assert fig["text"] in rec["stdout"], (bench, key)


def _fmt_of(fig) -> str:
    """The format spec that turns the recorded value into the recorded text."""
    value, text = fig["value"], fig["text"]
    if isinstance(value, (str, bool)):  # printed as is (True / False)
        return ""
    if isinstance(value, int):
        return "," if "," in text else ""
    decimals = len(text.split(".")[1]) if "." in text else 0
    return ("+" if text.startswith("+") else "") + ("," if "," in text else "") + f".{decimals}f"


def test_quoted_tables_are_printed_tables():
    for template, doc in ((TEMPLATE, DOC), (SPEED_TEMPLATE, SPEED_DOC)):
        for name in _placeholders(template):
            if name.startswith("table:"):
                bench = name.split(":")[1]
                table = make_doc.lookup(RESULTS, name)
                assert table in RESULTS["benchmarks"][bench]["stdout"]
                assert table.count("\n") >= 2 and table in doc


def test_template_types_no_measurements():
    prose = _prose(TEMPLATE)
    decimals = set(re.findall(r"(?<![\w.])\d+\.\d+(?![\w.])", prose))
    assert decimals <= ALLOWED_DECIMALS, f"numbers typed into bench/benchmarks.md.in: {decimals - ALLOWED_DECIMALS}"
    assert not [line for line in prose.splitlines() if line.lstrip().startswith("|")], \
        "a table typed into the template: quote the script's table with {{table:NAME:HEAD}}"


def test_render_speed_types_no_number():
    prose = _prose(SPEED_TEMPLATE)
    numbers = set(re.findall(r"[\w.,]*\d[\w.,]*", prose))
    assert numbers <= SPEED_CONSTANTS, f"numbers typed into bench/render_speed.md.in: {numbers - SPEED_CONSTANTS}"
    assert not [line for line in prose.splitlines() if line.lstrip().startswith("|")]
    bad = SPEED_TEMPLATE.replace("{{render_profile.decode_into_ms}}", "0.54", 1)
    assert set(re.findall(r"[\w.,]*\d[\w.,]*", _prose(bad))) - SPEED_CONSTANTS == {"0.54"}
    # the base commit the prose names is the one run_all gives bench/job_revisions.py
    args = {b[0]: b[2] for b in run_all.BENCHMARKS}["job_revisions"]
    assert args[args.index("--base") + 1] == "45e33f7"
    assert "--base 45e33f7" in make_doc.lookup(RESULTS, "cmd:job_revisions")


def test_pages_say_nothing_of_who_or_when():
    """The docs say why things are as they are, not who did what when (that is git's)."""
    texts = {**TEMPLATES, "make_doc.py": (BENCH / "make_doc.py").read_text(),
             "run_all.py": (BENCH / "run_all.py").read_text()}
    texts.update({f"docs/{p.name}": p.read_text() for p in sorted((ROOT / "docs").glob("*.md"))})
    assert "docs/render_speed.md" in texts
    for name, text in texts.items():
        found = re.findall(r"this\ssession|engineer[s']|issue\s[0-9]|this\sstop|lent\sto", text, re.I)
        assert not found, (name, found)


def test_template_check_catches_a_typed_figure():
    bad = TEMPLATE.replace("raw/job = {{render.job1.raw_per_job}}", "raw/job = 1.28")
    assert bad != TEMPLATE
    assert set(re.findall(r"(?<![\w.])\d+\.\d+(?![\w.])", _prose(bad))) - ALLOWED_DECIMALS == {"1.28"}


def test_missing_figure_is_an_error():
    with pytest.raises(make_doc.MissingFigure):
        make_doc.render("x {{render.no_such_figure}} y", RESULTS)
    with pytest.raises(make_doc.MissingFigure):
        make_doc.render("{{table:render:99}}", RESULTS)
    with pytest.raises(make_doc.MissingFigure):
        make_doc.render("{{table:render:no such header}}", RESULTS)
    assert make_doc.lookup(RESULTS, "table:render:shadows") == make_doc.lookup(RESULTS, "table:render:0")


def test_report_refuses_an_unprinted_figure(tmp_path):
    rep = Report("t", [])
    rep.print(f"rate {rep.figure('a', 1.2345, '.2f')}")
    rep.save(tmp_path / "ok.json")
    assert json.loads((tmp_path / "ok.json").read_text())["figures"]["a"]["text"] == "1.23"
    rep.figure("b", 7.0, ".1f")
    with pytest.raises(RuntimeError, match="not printed"):
        rep.save(tmp_path / "bad.json")
    with pytest.raises(KeyError):
        rep.figure("a", 1.0)


def test_raw_has_one_definition():
    """bench/render.py and bench/render_backends.py time raw with benchlib.draw_rate only."""
    for script in ("render.py", "render_backends.py"):
        src = (BENCH / script).read_text()
        assert "draw_rate(" in src, script
        assert "mjr_render" not in src and "raw_passes" not in src, script
