"""Check that every table published under docs/results is what its committed run logs give.

    python tools/check_results.py                 # check docs/results (exit 1 on a problem)
    python tools/check_results.py --write         # rewrite the recomputable tables that
                                                        # differ, and their PNG figures, instead

Reads ``docs/results/studies.yaml`` (what each study's tables are, where its logs are, the
``evosafe plot`` options or the analysis script that give the tables). For each study whose logs are committed it runs
``evosafe plot`` on them into a scratch folder and compares every table it names with the
committed file, byte for byte (figures are drawn too, but not compared: their bytes depend on
matplotlib's version). It fails on a table that differs, on a published table (a ``.md`` or
``.csv`` outside the logs folders, protocols and README.md) that no study names, on a study
whose logs folder or tables are missing, and on a study without logs that does not say why.
Prints one line per study.
"""

from __future__ import annotations

import argparse
import os
import shutil
import subprocess
import sys
import tempfile

import yaml

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
RESULTS = os.path.join(ROOT, "docs", "results")
NOT_TABLES = {"README.md", "protocol.md"}
PLOT_OPTIONS = {"algos", "baseline", "last_k", "at_steps"}


class Problem(Exception):
    pass


def load_manifest(results: str) -> dict:
    path = os.path.join(results, "studies.yaml")
    try:
        with open(path, encoding="utf-8") as fh:
            data = yaml.safe_load(fh) or {}
    except (OSError, yaml.YAMLError) as e:
        raise Problem(f"cannot read {path}: {e}") from None
    studies = data.get("studies")
    if not isinstance(studies, dict) or not studies:
        raise Problem(f"{path}: no studies")
    for name, entry in studies.items():
        if not isinstance(entry, dict) or not isinstance(entry.get("tables"), list):
            raise Problem(f"{path}: study {name} needs a list of tables")
        kinds = [k for k in ("logs", "lost", "source") if entry.get(k)]
        if len(kinds) != 1:
            raise Problem(f"{path}: study {name} needs exactly one of logs, lost (why its logs are gone) or source")
        if entry.get("script") and (entry.get("plot") or len(entry["tables"]) != 1 or not entry.get("logs")):
            raise Problem(f"{path}: study {name}: a script entry has logs and one table, and no plot options")
        unknown = set(entry.get("plot") or {}) - PLOT_OPTIONS
        if unknown:
            raise Problem(f"{path}: study {name}: unknown plot options {sorted(unknown)}")
    return studies


def published_tables(results: str, log_dirs: list[str]) -> set[str]:
    """Every .md / .csv under ``results`` that is a table: not in a logs folder, a run folder, a
    carried unfinished run, a protocol or a README."""
    found = set()
    for dirpath, dirs, files in os.walk(results):
        rel_dir = os.path.relpath(dirpath, results)
        dirs[:] = [d for d in dirs if d not in ("runs", "in_progress")]
        for f in files:
            rel = os.path.normpath(os.path.join(rel_dir, f))
            if f.endswith((".md", ".csv")) and f not in NOT_TABLES and not any(
                    rel.startswith(d.rstrip("/") + "/") for d in log_dirs):
                found.add(rel)
    return found


def recompute(results: str, entry: dict, scratch: str) -> None:
    """Write the entry's tables into ``scratch``: `evosafe plot` of its logs, or its script's
    standard output (one table; ``{results}`` in the arguments is the results folder)."""
    if entry.get("script"):
        script, *args = [str(a).replace("{results}", results) for a in entry["script"]]
        r = subprocess.run([sys.executable, os.path.join(ROOT, script), *args], capture_output=True, text=True,
                           cwd=ROOT)
        if r.returncode != 0:
            raise Problem(f"{script} exited {r.returncode}: {(r.stderr.strip().splitlines() or [''])[-1]}")
        with open(os.path.join(scratch, os.path.basename(entry["tables"][0])), "w", encoding="utf-8") as fh:
            fh.write(r.stdout)
        return
    from evosafe import api

    logs = os.path.join(results, entry["logs"])
    plot = dict(entry.get("plot") or {})
    api.plot(logs, out=scratch, algos=plot.get("algos"), baseline=plot.get("baseline"), last_k=plot.get("last_k"),
             at_steps=plot.get("at_steps"))


def check(results: str = RESULTS, write: bool = False, echo=print) -> list[str]:
    """Returns the problems found (empty: every table is what its logs give)."""
    try:
        studies = load_manifest(results)
    except Problem as e:
        return [str(e)]
    problems = []
    listed = {os.path.normpath(t) for e in studies.values() for t in e["tables"]}
    log_dirs = [os.path.normpath(e["logs"]) for e in studies.values() if e.get("logs")]
    for rel in sorted(published_tables(results, log_dirs) - listed):
        problems.append(f"{rel}: a published table that docs/results/studies.yaml does not name")
    for name, entry in studies.items():
        missing = [t for t in entry["tables"] if not os.path.exists(os.path.join(results, t))]
        if missing:
            problems.append(f"{name}: missing {', '.join(missing)}")
            continue
        if entry.get("lost"):
            echo(f"{name}: logs not kept ({' '.join(str(entry['lost']).split())})")
            continue
        if entry.get("source"):
            echo(f"{name}: copied from {' '.join(str(entry['source']).split())}")
            continue
        if not os.path.isdir(os.path.join(results, entry["logs"])):
            problems.append(f"{name}: its logs folder {entry['logs']} is missing")
            continue
        if not entry["tables"]:
            echo(f"{name}: logs committed ({entry.get('checked_by', 'no table of its own')})")
            continue
        scratch = tempfile.mkdtemp(prefix="check-results-")
        try:
            recompute(results, entry, scratch)
            differ, rewritten = [], False
            for table in entry["tables"]:
                committed = os.path.join(results, table)
                fresh = os.path.join(scratch, os.path.basename(table))
                if not os.path.exists(fresh):
                    differ.append(f"{table} (not produced)")
                elif open(fresh, "rb").read() != open(committed, "rb").read():
                    if write:
                        shutil.copyfile(fresh, committed)
                        rewritten = True
                    else:
                        differ.append(table)
            if write:  # and the figures beside the tables, where the tables changed or none is there
                folder = os.path.join(results, os.path.dirname(entry["tables"][0]))
                for f in sorted(os.listdir(scratch)):
                    if f.endswith(".png") and (rewritten or not os.path.exists(os.path.join(folder, f))):
                        shutil.copyfile(os.path.join(scratch, f), os.path.join(folder, f))
            if differ:
                problems.append(f"{name}: recomputed from {entry['logs']}, differs: {', '.join(differ)}")
            else:
                echo(f"{name}: recomputed from {entry['logs']}: {', '.join(entry['tables'])}"
                     + (", written" if write else ", identical"))
        except Exception as e:  # noqa: BLE001 - any failure to recompute is a problem to report
            problems.append(f"{name}: could not recompute from {entry['logs']}: {type(e).__name__}: {e}")
        finally:
            shutil.rmtree(scratch, ignore_errors=True)
    return problems


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--results", default=RESULTS, help="the results folder (default docs/results)")
    ap.add_argument("--write", action="store_true",
                    help="rewrite the recomputable tables and their PNG figures instead of comparing")
    args = ap.parse_args(argv)
    problems = check(args.results, args.write)
    for p in problems:
        print(f"PROBLEM {p}", file=sys.stderr)
    return 1 if problems else 0


if __name__ == "__main__":
    sys.exit(main())
