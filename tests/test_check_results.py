"""tools/check_results.py: every table under docs/results is what its committed logs give,
or says why its logs are gone."""

import importlib.util
import os
import shutil

import pytest
import yaml

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
RERUN = os.path.join(ROOT, "docs", "results", "turtlebot3_rerun", "runs")


def load_checker():
    spec = importlib.util.spec_from_file_location("check_results", os.path.join(ROOT, "tools", "check_results.py"))
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


@pytest.mark.slow
def test_every_published_table_is_what_its_committed_logs_give():
    lines = []
    assert load_checker().check(echo=lines.append) == []
    assert any(line.startswith("turtlebot3_rerun: recomputed from turtlebot3_rerun/runs") for line in lines), lines


def small_results(tmp_path):
    """A results folder of one study from four of the rerun's committed runs, its tables written
    by the checker itself, and one study whose logs are gone."""
    results = tmp_path / "results"
    for algo in ("ppo", "sm-ppo"):
        for seed in (0, 1):
            rel = os.path.join(algo, "TurtleBot3Nav-v0", f"seed-{seed}")
            shutil.copytree(os.path.join(RERUN, rel), results / "small" / "runs" / rel)
    (results / "old").mkdir()
    (results / "old" / "results.md").write_text("| a table |\n")
    (results / "small" / "results.md").write_text("")
    (results / "small" / "results.csv").write_text("")
    manifest = {"studies": {
        "small": {"tables": ["small/results.md", "small/results.csv"], "logs": "small/runs",
                  "plot": {"algos": ["ppo", "sm-ppo"]}},
        "old": {"tables": ["old/results.md"], "lost": "its runs were not kept"}}}
    (results / "studies.yaml").write_text(yaml.safe_dump(manifest))
    checker = load_checker()
    assert checker.check(str(results), write=True, echo=lambda _: None) == []
    return checker, results, manifest


def test_a_changed_number_an_unnamed_table_and_an_unexplained_study_are_found(tmp_path):
    checker, results, manifest = small_results(tmp_path)
    md = results / "small" / "results.md"
    assert "| TurtleBot3Nav-v0 | ppo | 2 |" in md.read_text()  # the table the plot wrote, of those four runs
    assert checker.check(str(results), echo=lambda _: None) == []

    text = md.read_text()
    row = next(line for line in text.splitlines() if line.startswith("| TurtleBot3Nav-v0 | ppo |"))
    cells = row.split("|")
    cells[4] = cells[4].replace(".", "0.", 1)  # the mean return, ten times larger
    md.write_text(text.replace(row, "|".join(cells)))
    assert checker.check(str(results), echo=lambda _: None) == [
        "small: recomputed from small/runs, differs: small/results.md"]
    md.write_text(text)

    (results / "old" / "extra.csv").write_text("x\n")
    assert checker.check(str(results), echo=lambda _: None) == [
        "old/extra.csv: a published table that docs/results/studies.yaml does not name"]
    os.remove(results / "old" / "extra.csv")

    del manifest["studies"]["old"]["lost"]
    (results / "studies.yaml").write_text(yaml.safe_dump(manifest))
    (problem,) = checker.check(str(results), echo=lambda _: None)
    assert "study old needs exactly one of logs, lost" in problem


def test_missing_logs_or_tables_are_found(tmp_path):
    checker, results, _ = small_results(tmp_path)
    os.remove(results / "old" / "results.md")
    assert checker.check(str(results), echo=lambda _: None) == ["old: missing old/results.md"]
    (results / "old" / "results.md").write_text("| a table |\n")
    shutil.rmtree(results / "small" / "runs" / "sm-ppo")
    (problem,) = checker.check(str(results), echo=lambda _: None)
    assert problem.startswith("small: could not recompute from small/runs: EvosafeError: no runs of sm-ppo")


def test_a_script_table_is_its_scripts_output_on_the_committed_logs(tmp_path):
    checker, results, manifest = small_results(tmp_path)
    manifest["studies"]["slopes"] = {"tables": ["small/slopes.md"], "logs": "small/runs",
                                     "script": ["studies/analysis/convergence_report.py", "2M={results}/small/runs"]}
    (results / "studies.yaml").write_text(yaml.safe_dump(manifest))
    (results / "small" / "slopes.md").write_text("")
    assert checker.check(str(results), write=True, echo=lambda _: None) == []
    text = (results / "small" / "slopes.md").read_text()
    assert "| 2M | ppo | 2 | 1,998,848 | 25 |" in text and "**does not hold**" in text
    (results / "small" / "slopes.md").write_text(text.replace("does not hold", "holds"))
    assert checker.check(str(results), echo=lambda _: None) == [
        "slopes: recomputed from small/runs, differs: small/slopes.md"]
