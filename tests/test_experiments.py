"""Sweeps (local processes and Ray), restarts after a kill, and the analysis of a study."""

import csv
import gzip
import glob
import os
import shutil
import signal
import subprocess
import sys
import time

import numpy as np
import pytest
import yaml

from evosafe import checkpoint as ckpt
from evosafe.errors import EvosafeError
from evosafe.experiments.analysis import (analyse, at_convergence, bootstrap_diff_ci, compare_to, hypervolume,
                                         pareto_front)
from evosafe.experiments.spec import load_experiment
from evosafe.experiments.sweep import LocalBackend, run_sweep

TINY = {"num_envs": 4, "steps_per_epoch": 256, "batch_size": 64, "update_iters": 1, "tensorboard": False,
        "env_options": {"max_steps": 64}, "cost_limit": 5.0}


def write_exp(path, algorithms, seeds=2, steps=768, **extra):
    spec = {"name": "tiny", "env": "TurtleBot3Nav-v0", "seeds": seeds, "steps": steps, "common": TINY,
            "algorithms": algorithms, **extra}
    path.write_text(yaml.safe_dump(spec))
    return str(path)


def cli(*args, **kw):
    return subprocess.run([sys.executable, "-m", "evosafe.cli", *args], capture_output=True, text=True, **kw)


def mtimes(root):
    return {os.path.join(d, f): os.stat(os.path.join(d, f)).st_mtime_ns
            for d, _, fs in os.walk(root) for f in fs if f in ("progress.csv", "latest.pt")}


def test_sweep_budget_and_seed_overrides(tmp_path):
    exp = write_exp(tmp_path / "e.yaml", {"ppo": {}, "ppo-lag": {}})
    small = load_experiment(exp, steps=512, seeds=3)
    runs = small.runs(str(tmp_path))
    assert len(runs) == 6 and {r.seed for r in runs} == {0, 1, 2}
    assert all(r.overrides["steps"] == 512 for r in runs) and small.source["steps"] == 512
    for flag in ("--steps", "--seeds"):
        r = cli("sweep", exp, flag, "0", "--out", str(tmp_path / "o"))
        assert r.returncode == 2 and flag in r.stderr and "Traceback" not in r.stderr


def test_sweep_of_a_part_of_the_file_keeps_only_the_algorithms_and_envs_named(tmp_path):
    spec = {"name": "two", "envs": ["TurtleBot3Nav-v0", "SafetyPointGoal1-v0"], "seeds": [0, 5], "steps": 512,
            "common": {"tensorboard": False}, "algorithms": {"ppo": {}, "ppo-lag": {}, "cpo": {}}}
    (tmp_path / "e.yaml").write_text(yaml.safe_dump(spec, sort_keys=False))
    part = load_experiment(str(tmp_path / "e.yaml"), only_algos=["cpo", "ppo"], only_envs=["SafetyPointGoal1-v0"])
    assert [(r.name, r.env, r.seed) for r in part.runs(str(tmp_path))] == [
        ("ppo", "SafetyPointGoal1-v0", 0), ("ppo", "SafetyPointGoal1-v0", 5),
        ("cpo", "SafetyPointGoal1-v0", 0), ("cpo", "SafetyPointGoal1-v0", 5)]  # the file's order
    assert part.source["algorithms"] == spec["algorithms"]  # the folder still describes the whole study
    for flag, value, says in (("--algos", "ppo,sac", "sac not in"), ("--envs", "Nope-v0", "Nope-v0 not in"),
                              ("--algos", "", "nothing named")):
        r = cli("sweep", str(tmp_path / "e.yaml"), flag, value, "--out", str(tmp_path / "o"))
        assert r.returncode == 2 and says in r.stderr and "Traceback" not in r.stderr, r.stderr
        assert not (tmp_path / "o").exists()  # refused before anything is written


class RecordingBackend:
    """Runs nothing: notes the order in which the sweep hands out its jobs, and calls each done."""

    def __init__(self):
        self.order = []

    def run(self, jobs, on_done):
        for key, *_ in jobs:
            self.order.append(key)
            on_done(key, {"rc": 0, "status": "new", "reason": ""})


def test_a_sweep_starts_its_interrupted_runs_before_its_new_ones(tmp_path):
    exp = load_experiment(write_exp(tmp_path / "e.yaml", {"ppo": {}, "ppo-lag": {}}, seeds=3))
    out = str(tmp_path / "out")

    def state(algo, seed, finished):
        ckpt.save(ckpt.checkpoint_path(os.path.join(out, algo, "TurtleBot3Nav-v0", f"seed-{seed}")),
                  {"format": ckpt.FORMAT, "config": {}, "epoch": 1, "total_steps": 256, "finished": finished,
                   "agent": {}, "algo": {}, "episodes": {}})
    state("ppo-lag", 2, False)   # interrupted, last in the file's order
    state("ppo-lag", 0, False)   # interrupted
    state("ppo", 1, True)        # finished: not run again
    backend = RecordingBackend()
    summary = run_sweep(exp, out, backend, echo=lambda *_: None)
    assert backend.order == ["ppo-lag/TurtleBot3Nav-v0/seed-0", "ppo-lag/TurtleBot3Nav-v0/seed-2",
                             "ppo/TurtleBot3Nav-v0/seed-0", "ppo/TurtleBot3Nav-v0/seed-2",
                             "ppo-lag/TurtleBot3Nav-v0/seed-1"]
    assert summary["skipped"] == ["ppo/TurtleBot3Nav-v0/seed-1"] and len(summary["resumed"]) == 2


@pytest.mark.slow
def test_local_sweep_then_rerun_skips_everything(tmp_path):
    exp = write_exp(tmp_path / "e.yaml", {"ppo": {}, "ppo-lag": {}})
    out = tmp_path / "out"
    r = cli("sweep", exp, "--out", str(out), "--workers", "2")
    assert r.returncode == 0, r.stdout + r.stderr
    assert "4 done, 0 resumed, 0 skipped" in r.stdout
    for algo in ("ppo", "ppo-lag"):
        for seed in (0, 1):
            rows = list(csv.DictReader(open(out / algo / "TurtleBot3Nav-v0" / f"seed-{seed}" / "progress.csv")))
            assert len(rows) == 3
    cfg = yaml.safe_load(open(out / "ppo-lag" / "TurtleBot3Nav-v0" / "seed-1" / "config.yaml"))
    assert cfg["algo"] == "ppo-lag" and cfg["seed"] == 1 and cfg["cost_limit"] == 5.0
    before = mtimes(out)
    r = cli("sweep", exp, "--out", str(out))
    assert r.returncode == 0 and "0 done, 0 resumed, 4 skipped" in r.stdout
    assert mtimes(out) == before


@pytest.mark.slow
def test_killed_sweep_resumes_without_recomputing_finished_runs(tmp_path):
    exp = write_exp(tmp_path / "e.yaml", {"ppo": {"checkpoint_every": 1, "update_iters": 8, "batch_size": 16}},
                    seeds=3, steps=256 * 12)
    out = tmp_path / "out"
    proc = subprocess.Popen([sys.executable, "-m", "evosafe.cli", "sweep", exp, "--out", str(out), "--workers", "1"],
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, start_new_session=True)
    seed1 = out / "ppo" / "TurtleBot3Nav-v0" / "seed-1" / "progress.csv"
    deadline = time.time() + 120
    while time.time() < deadline and not (seed1.exists() and len(seed1.read_text().splitlines()) >= 4):
        time.sleep(0.01)
    os.killpg(proc.pid, signal.SIGKILL)  # the sweep and the run it was running
    proc.wait()
    finished = out / "ppo" / "TurtleBot3Nav-v0" / "seed-0"
    before = os.stat(finished / "checkpoints" / "latest.pt").st_mtime_ns
    r = cli("sweep", exp, "--out", str(out))
    assert r.returncode == 0, r.stdout
    assert "1 done, 1 resumed, 1 skipped" in r.stdout, r.stdout
    assert os.stat(finished / "checkpoints" / "latest.pt").st_mtime_ns == before
    rows = list(csv.DictReader(open(seed1)))
    assert [int(x["Train/Epoch"]) for x in rows] == list(range(12))  # resumed: no duplicated epochs


@pytest.mark.slow
def test_a_failing_run_is_reported_and_does_not_stop_the_others(tmp_path):
    # a bad option is refused before the sweep starts; this run fails only when it starts: a
    # regular file sits where its run directory goes
    exp = write_exp(tmp_path / "e.yaml", {"ppo": {}, "broken": {"algo": "ppo"}}, seeds=1)
    out = tmp_path / "out"
    (out / "broken" / "TurtleBot3Nav-v0").mkdir(parents=True)
    (out / "broken" / "TurtleBot3Nav-v0" / "seed-0").write_text("in the way")
    r = cli("sweep", exp, "--out", str(out), "--workers", "2")
    assert r.returncode == 1
    assert "1 done, 0 resumed, 0 skipped (finished before), 1 failed" in r.stdout
    assert "broken/TurtleBot3Nav-v0/seed-0" in r.stdout and "exists and is not a directory" in r.stdout
    assert (out / "ppo" / "TurtleBot3Nav-v0" / "seed-0" / "checkpoints" / "latest.pt").exists()


@pytest.mark.slow
@pytest.mark.xdist_group("ray")  # make test runs the Ray tests one after another, on one worker
def test_ray_backend_runs_a_tiny_sweep(tmp_path):
    pytest.importorskip("ray")
    exp = write_exp(tmp_path / "e.yaml", {"ppo": {}}, seeds=2, steps=512)
    out = tmp_path / "out"
    # A sweep without --address starts its own Ray: a cluster this machine already knows of (here a
    # RAY_ADDRESS where nothing listens, as a bare ray.init() would try to join) is not joined.
    env = {**os.environ, "RAY_ADDRESS": "127.0.0.1:1"}
    r = cli("sweep", exp, "--out", str(out), "--backend", "ray", "--workers", "2", timeout=900, env=env)
    assert r.returncode == 0, r.stdout + r.stderr
    assert "2 done" in r.stdout
    assert (out / "ppo" / "TurtleBot3Nav-v0" / "seed-1" / "checkpoints" / "latest.pt").exists()


@pytest.mark.slow
def test_experiment_files_are_validated_up_front(tmp_path):
    bad = write_exp(tmp_path / "b.yaml", {"ppo": {"stepz": 3}})
    with pytest.raises(EvosafeError, match="unknown config key"):
        load_experiment(bad)
    bad2 = write_exp(tmp_path / "c.yaml", {"nope": {}})
    with pytest.raises(EvosafeError, match="unknown algorithm"):
        load_experiment(bad2)
    r = cli("sweep", bad2)
    assert r.returncode == 2 and len(r.stderr.strip().splitlines()) == 1
    root = os.path.join(os.path.dirname(__file__), "..")
    for path in sorted(glob.glob(os.path.join(root, "studies", "*.yaml")) +
                       glob.glob(os.path.join(root, "studies", "records", "*.yaml"))):
        assert load_experiment(path).runs("x"), path  # every shipped experiment file still loads


def test_pareto_front_and_hypervolume_by_hand():
    pts = [(1.0, 1.0), (2.0, 3.0), (3.0, 2.0), (0.5, 0.2)]
    assert [pts[i] for i in pareto_front(pts)] == [(0.5, 0.2), (1.0, 1.0), (2.0, 3.0)]
    # reference (4, 0): strips [0.5,1) x 0.2, [1,2) x 1, [2,4) x 3 -> 0.1 + 1 + 6
    assert hypervolume(pts, (4.0, 0.0)) == pytest.approx(7.1)
    assert hypervolume([(5.0, 1.0)], (4.0, 0.0)) == 0.0


def test_differences_from_a_baseline_by_hand():
    # constant seeds: the interval collapses onto the exact difference of means
    assert bootstrap_diff_ci([3.0, 3.0, 3.0], [1.0, 1.0]) == (2.0, 2.0)
    # x = {0, 10}, y = {0}: resampled means of x are 0, 5 or 10 (prob 1/4, 1/2, 1/4): 2.5%/97.5% -> 0, 10
    assert bootstrap_diff_ci([0.0, 10.0], [0.0]) == (0.0, 10.0)
    groups = {("E", "ppo"): [(100.0, 20.0, None), (120.0, 22.0, None)],
              ("E", "sm"): [(50.0, 21.0, None), (70.0, 21.0, None)]}
    rows = {r["metric"]: r for r in compare_to(groups, "ppo")}
    assert rows["cost"]["diff"] == -50.0 and rows["return"]["diff"] == 0.0
    lo, hi = rows["cost"]["ci"]
    assert lo == -70.0 and hi == -30.0  # extremes: 50 - 120 and 70 - 100, each with prob 1/16 > 2.5%


def test_at_convergence_is_the_mean_of_the_last_k_epochs():
    rows = [{"Metrics/EpRet": str(v), "Metrics/EpCost": str(10 * v)} for v in range(20)]
    rows[-1]["Metrics/EpRet"] = "nan"
    ret, cost = at_convergence(rows, 4)
    assert ret == pytest.approx(np.mean([16, 17, 18])) and cost == pytest.approx(np.mean([160, 170, 180, 190]))


def test_plot_reads_our_runs_and_omnisafe_runs(tmp_path):
    # an OmniSafe-shaped run: <algo>-{<env>}/seed-000-<time>/progress.csv, its own extra columns
    for algo, seeds in (("PPOLag-{SafetyPointGoal1-v0}", 3), ("CPO-{SafetyPointGoal1-v0}", 2)):
        for s in range(seeds):
            d = tmp_path / "omni" / algo / f"seed-{s:03d}-2024-01-01"
            d.mkdir(parents=True)
            rng = np.random.default_rng(s)
            with open(d / "progress.csv", "w", newline="") as fh:
                w = csv.writer(fh)
                w.writerow(["Metrics/EpRet", "Metrics/EpCost", "Metrics/EpLen", "Train/Epoch", "TotalEnvSteps", "Loss/Loss_pi"])
                for e in range(15):
                    w.writerow([e + rng.normal(), 30 - e + rng.normal(), 1000, e, 2000 * (e + 1), 0.1])
    md, paths = analyse(str(tmp_path / "omni"), last_k=5)
    assert "PPOLag-{SafetyPointGoal1-v0}" in md and "| 3 |" in md
    assert any(p.endswith(".png") for p in paths) and any(p.endswith(".svg") for p in paths)
    rows = list(csv.DictReader(open(tmp_path / "omni" / "results.csv")))
    assert {r["algorithm"] for r in rows} == {"PPOLag-{SafetyPointGoal1-v0}", "CPO-{SafetyPointGoal1-v0}"}


@pytest.mark.slow
def test_plot_of_a_sweep_writes_figures_and_table(tmp_path):
    exp = write_exp(tmp_path / "e.yaml", {"ppo": {}, "ppo-lag": {}}, seeds=2, steps=768)
    out = tmp_path / "out"
    summary = run_sweep(load_experiment(exp), str(out), LocalBackend(2), echo=lambda *_: None)
    assert len(summary["done"]) == 4
    r = cli("plot", str(out), "--last-k", "2")
    assert r.returncode == 0, r.stderr
    for f in ("pareto-TurtleBot3Nav-v0.png", "pareto-TurtleBot3Nav-v0.svg", "curves-TurtleBot3Nav-v0.png",
              "results.md", "results.csv"):
        assert (out / f).exists(), f
    rows = list(csv.DictReader(open(out / "results.csv")))
    assert {r["algorithm"] for r in rows} == {"ppo", "ppo-lag"} and all(r["seeds"] == "2" for r in rows)
    assert all(r["cost_limit"] == "5" for r in rows)
    assert cli("plot", str(tmp_path / "empty-nothing")).returncode == 2
    # a subset of the algorithms, written elsewhere (the ablation's figure from a shared folder)
    r = cli("plot", str(out), "--last-k", "2", "--algos", "ppo-lag", "--out", str(tmp_path / "sub"))
    assert r.returncode == 0, r.stderr
    sub = list(csv.DictReader(open(tmp_path / "sub" / "results.csv")))
    assert [r["algorithm"] for r in sub] == ["ppo-lag"]
    assert [r for r in rows if r["algorithm"] == "ppo-lag"] == sub
    md = open(out / "results.md").read()
    assert "Difference from ppo" in md and "| TurtleBot3Nav-v0 | ppo-lag |" in md.split("Difference from ppo")[1]
    bad = cli("plot", str(out), "--algos", "ppo,cpo")
    assert bad.returncode == 2 and "no runs of cpo" in bad.stderr


@pytest.mark.slow
def test_baselines_study_script(tmp_path):
    """The #5 study script end to end on one short run: the table, then a rerun that reuses it."""
    script = os.path.join(os.path.dirname(__file__), "..", "studies", "analysis", "baselines_turtlebot3.py")
    from evosafe.experiments.diagnostics import costliest_share

    assert costliest_share(np.array([0.0] * 18 + [10.0, 90.0])) == pytest.approx(1.0)  # 2 of 20 carry it all
    assert costliest_share(np.array([0.0] * 17 + [5.0, 15.0, 80.0])) == pytest.approx(0.95)  # (80 + 15) / 100
    assert costliest_share(np.array([1.0] * 10)) == pytest.approx(0.1)
    assert costliest_share(np.zeros(5)) == 0.0
    args = [sys.executable, script, "--steps", "32768", "--algos", "ppo", "--out", str(tmp_path), "--eval-episodes", "3"]
    first = subprocess.run(args, capture_output=True, text=True, check=False)
    assert first.returncode == 0, first.stderr
    row = next(line for line in first.stdout.splitlines() if line.startswith("| ppo |"))
    cells = [c.strip() for c in row.strip("|").split("|")]
    assert cells[3] in ("0/1", "1/1") and cells[-1].endswith(" s") and float(cells[2]) >= 0
    assert (tmp_path / "ppo" / "TurtleBot3Nav-v0" / "seed-0" / "progress.csv").exists()  # a sweep's layout
    again = subprocess.run(args, capture_output=True, text=True, check=False)
    assert again.returncode == 0 and "0 runs to do" in again.stderr and again.stdout == first.stdout  # reused
    changed = subprocess.run(args + ["--cost-limit", "30"], capture_output=True, text=True, check=False)
    assert changed.returncode == 2 and "choose another --out" in changed.stderr  # not taken for a run of limit 30


@pytest.mark.slow
def test_cost_tail_script(tmp_path):
    """One row per algorithm of a sweep folder, its figures those of the runs' own evaluation."""
    from evosafe.evaluation import load_agent, run_episodes
    from evosafe.experiments.diagnostics import costliest_share

    exp = write_exp(tmp_path / "exp.yaml", {"ppo": {}, "ppo-lag": {}}, seeds=2, steps=512)
    out = tmp_path / "sweep"
    assert cli("sweep", exp, "--out", str(out)).returncode == 0
    script = os.path.join(os.path.dirname(__file__), "..", "studies", "analysis", "cost_tail.py")
    res = subprocess.run([sys.executable, script, str(out), "--algos", "ppo,ppo-lag", "--episodes", "3", "--stuck", "10"],
                         capture_output=True, text=True, check=False)
    assert res.returncode == 0, res.stderr
    rows = {r.split("|")[1].strip(): [c.strip() for c in r.strip("|").split("|")]
            for r in res.stdout.splitlines() if r.startswith("| ppo")}
    costs = []  # the figures from the evaluation itself, one run at a time
    for seed in (0, 1):
        agent, cfg = load_agent(str(out / "ppo-lag" / "TurtleBot3Nav-v0" / f"seed-{seed}"))
        costs.append(run_episodes(agent, cfg.env, cfg.env_options, 3, 10_000, deterministic=False)[1])
    c = np.concatenate(costs)
    assert rows["ppo-lag"][1:] == ["2", f"{c.mean():.1f}", f"{np.median(c):.0f}", f"{costliest_share(c):.0%}",
                                   f"{np.mean(c >= 10):.1%}"]
    assert set(rows) == {"ppo", "ppo-lag"}
    bad = subprocess.run([sys.executable, script, str(out), "--algos", "cpo"], capture_output=True, text=True, check=False)
    assert bad.returncode == 2 and "no runs of cpo" in bad.stderr


def test_peer_table_reads_omnisafe_and_evosafe_progress_files(tmp_path, capsys):
    import importlib.util

    root = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
    spec = importlib.util.spec_from_file_location("peer_table", os.path.join(root, "studies", "analysis", "peer_table.py"))
    peer = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(peer)
    omni = tmp_path / "omni" / "CPO-{TurtleBot3Nav-v0}" / "seed-000-2026"
    omni.mkdir(parents=True)
    # an OmniSafe-like file: extra text-free columns, a first epoch without finished episodes
    rows = ["Metrics/EpRet,Metrics/EpCost,Metrics/EpLen,TotalEnvSteps,Misc/OptimCase",
            "nan,nan,nan,16384,1"] + [f"{20 + e},{40 - 2 * e},1000,{16384 * (e + 2)},2" for e in range(12)]
    (omni / "progress.csv").write_text("\n".join(rows) + "\n")
    ours = tmp_path / "ours" / "seed-0"
    ours.mkdir(parents=True)
    (ours / "progress.csv").write_text("Train/Epoch,Metrics/EpRet,Metrics/EpCost,TotalEnvSteps\n0,1.0,30.0,8192\n"
                                       "1,3.0,20.0,16384\n")
    out = peer.table([("omni", [str(tmp_path / "omni")]), ("ours", [str(ours)])], last_k=10, limit=25.0)
    lines = out.splitlines()
    # omni: the last 10 epochs are e = 2..11: return 20 + 6.5 = 26.5, cost 40 - 13 = 27
    assert lines[2] == "| omni | 1 | 26.50 / 27.0 | 26.50 | 27.0 [27.0, 27.0] | 0/1 | 212,992 |"
    assert lines[3] == "| ours | 1 | 2.00 / 25.0 | 2.00 | 25.0 [25.0, 25.0] | 1/1 | 16,384 |"
    cpo = tmp_path / "cpo" / "seed-3"
    cpo.mkdir(parents=True)
    (cpo / "progress.csv").write_text("Metrics/EpRet,Metrics/EpCost,TotalEnvSteps,Misc/CPOCase,Misc/AcceptedStep,"
                                      "Time/Total\n1,30,8192,1,0,1.5\n2,20,16384,0,-1,3.0\n3,10,24576,3,2,4.6\n"
                                      "3,10,32768,1,-1,6.2\n")
    assert peer.cpo_cases([("v", [str(tmp_path / "cpo")])]).splitlines()[2] == "| v | seed-3 | 1 / 2 / 0 / 1 / 0 | 2 of 4 | 6 |"
    with pytest.raises(peer.PeerTableError, match="not a CPO run"):
        peer.cpo_cases([("omni", [str(tmp_path / "omni")])])  # no AcceptanceStep: not what OmniSafe's CPO logs
    ocpo = tmp_path / "ocpo" / "CPO-{TurtleBot3Nav-v0}" / "seed-001-2026"
    ocpo.mkdir(parents=True)
    (ocpo / "progress.csv").write_text("Metrics/EpRet,Metrics/EpCost,TotalEnvSteps,Misc/OptimCase,Misc/AcceptanceStep,"
                                       "Time/Total\n1,30,16384,0,1,10.2\n2,20,32768,3,0,20.9\n3,10,49152,3,2,31.6\n")
    assert peer.cpo_cases([("o", [str(tmp_path / "ocpo")])]).splitlines()[2] == \
        "| o | seed-001-2026 | 1 / 0 / 0 / 2 / 0 | 1 of 3 | 32 |"
    assert peer.main([f"ours={ours}", "--cpo-cases"]) == 2  # a table fails: nothing printed, one line, exit 2
    out, err = capsys.readouterr()
    assert out == "" and err.startswith("peer_table: ") and "not a CPO run" in err and len(err.splitlines()) == 1


def test_validation_file_runs_both_accountings_in_order(tmp_path):
    import importlib.util

    root = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
    spec = importlib.util.spec_from_file_location("validation_file", os.path.join(root, "tools", "validation_file.py"))
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    front = {"name": "t-front", "env": "TurtleBot3Nav-v0", "steps": 4096, "seeds": [1000, 1001],
             "common": {"tensorboard": False}, "algorithms": {
                 "sm-ppo-trial-0003": {"mut_std": 0.001, "algo": "sm-ppo"},
                 "sm-ppo-trial-0001": {"population": 4, "algo": "sm-ppo"}, "ppo": {}}}
    (tmp_path / "front.yaml").write_text(yaml.safe_dump(front, sort_keys=False))  # as --export-best writes it
    assert mod.main([str(tmp_path / "front.yaml"), str(tmp_path / "v.yaml"), "--seeds", "3"]) == 0
    exp = load_experiment(str(tmp_path / "v.yaml"))
    assert list(exp.algorithms) == ["ppo", "sm-ppo-trial-0003", "sm-ppo-trial-0001", "sm-ppo-trial-0003-counted",
                                    "sm-ppo-trial-0001-counted"]
    assert exp.seeds == [0, 1, 2] and exp.steps == 4096
    assert exp.algorithms["sm-ppo-trial-0001-counted"] == {"population": 4, "algo": "sm-ppo", "count_eval_steps": True}
    assert "count_eval_steps" not in exp.algorithms["sm-ppo-trial-0001"]


@pytest.mark.parametrize("script", sorted(
    os.path.join(d, f) for d in ("benchmarks", "studies/analysis", "tools", "examples")
    for f in os.listdir(os.path.join(os.path.dirname(os.path.dirname(os.path.abspath(__file__))), d))
    if f.endswith(".py")))
def test_every_script_imports(script):
    """The scripts beside the library import what the library still has (none runs here; their
    tables are benchmarks and studies): a stale import fails here, not in a user's session."""
    import importlib.util

    root = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
    spec = importlib.util.spec_from_file_location(f"script_{os.path.basename(script)[:-3]}", os.path.join(root, script))
    assert 'if __name__ == "__main__":' in open(os.path.join(root, script)).read()  # its work waits for main
    spec.loader.exec_module(importlib.util.module_from_spec(spec))  # the module level: its imports


def test_default_change_compares_old_and_new_runs_on_the_seeds_asked(tmp_path, capsys):
    import importlib.util

    root = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
    spec = importlib.util.spec_from_file_location("default_change", os.path.join(root, "studies", "analysis", "default_change.py"))
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)

    def runs(name, ret, cost, seeds):
        for s in seeds:  # 12 epochs; the last 10 average to ret(s) and cost(s): epochs 0-1 are far off
            d = tmp_path / name / "TurtleBot3Nav-v0" / f"seed-{s}"
            d.mkdir(parents=True)
            rows = ["Metrics/EpRet,Metrics/EpCost,TotalEnvSteps"] + [f"-99,999,{8192 * (e + 1)}" for e in range(2)]
            rows += [f"{ret(s)},{cost(s)},{8192 * (e + 3)}" for e in range(10)]
            (d / "progress.csv").write_text("\n".join(rows) + "\n")
        return str(tmp_path / name)

    old = runs("cpo-before", lambda s: 25.0, lambda s: 40.0 + 10 * (s == 0), range(4))
    new = runs("cpo", lambda s: 24.0 + (s == 1), lambda s: 20.0, range(5))
    r = mod.compare(old, new, mod.parse_seeds("2-3"), last_k=10)
    assert r["seeds"] == [2, 3] and r["steps"] == 8192 * 12
    assert r["return"] == (25.0, 24.0, -1.0, (-1.0, -1.0)) and r["cost"] == (40.0, 20.0, -20.0, (-20.0, -20.0))
    r = mod.compare(old, new, None, last_k=10)  # the seeds both hold: 0-3
    assert r["seeds"] == [0, 1, 2, 3] and r["cost"][:3] == (42.5, 20.0, -22.5) and r["return"][:3] == (25.0, 24.25, -0.75)
    assert r["cost"][3][0] < -22.5 < r["cost"][3][1]
    assert mod.parse_seeds("0,3-5") == [0, 3, 4, 5]
    assert mod.main([f"{old}={new}", "--seeds", "2-3"]) == 0
    assert capsys.readouterr().out.splitlines()[2] == \
        "| cpo-before -> cpo | 2-3 | 25.00 / 24.00 | 40.0 / 20.0 | -1.00 [-1.00, -1.00] | -20.0 [-20.0, -20.0] | 98,304 |"
    with pytest.raises(EvosafeError, match=r"seeds \[4\] are not in both"):
        mod.compare(old, new, [3, 4], last_k=10)
    # a user's mistake: one line on stderr, exit 2, and no half-printed table
    capsys.readouterr()
    assert mod.main([f"{old}={new}", f"{old}={tmp_path / 'nowhere'}"]) == 2
    out, err = capsys.readouterr()
    assert out == "" and err.strip() == f"default_change: {tmp_path / 'nowhere'} is not a folder"


def _fake_runs(root, algos, seeds, cost_of, ret_of, provenance=None):
    """Run folders in a sweep's layout holding only progress.csv (and a config.yaml when given a
    provenance), 10 epochs each at constant return and cost."""
    for algo in algos:
        for s in seeds:
            d = root / algo / "E-v0" / f"seed-{s}"
            d.mkdir(parents=True)
            with open(d / "progress.csv", "w", newline="") as fh:
                w = csv.writer(fh)
                w.writerow(["Train/Epoch", "TotalEnvSteps", "Metrics/EpRet", "Metrics/EpCost"])
                for e in range(10):
                    w.writerow([e, 1000 * (e + 1), ret_of(algo, s), cost_of(algo, s)])
            if provenance is not None:
                (d / "config.yaml").write_text(yaml.safe_dump({"cost_limit": 25.0, "provenance": provenance(algo, s)}))


def test_intervals_do_not_depend_on_the_order_runs_are_found_in(tmp_path):
    from evosafe.experiments.analysis import find_runs, summarize

    rng = np.random.default_rng(0)
    costs = {(a, s): float(rng.uniform(0, 100)) for a in ("ppo", "sm") for s in range(8)}
    _fake_runs(tmp_path, ("ppo", "sm"), range(8), lambda a, s: costs[(a, s)], lambda a, s: 20.0 + s)
    runs = find_runs(str(tmp_path))
    assert [(r["algo"], r["seed"]) for r in runs] == [(a, s) for a in ("ppo", "sm") for s in range(8)]
    base_groups, base_table = summarize(runs, 10)
    for k in range(5):  # any order the filesystem could list them in
        shuffled = [runs[i] for i in np.random.default_rng(k).permutation(len(runs))]
        groups, table = summarize(shuffled, 10)
        assert [(t["cost_ci"], t["return_ci"]) for t in table] == [(t["cost_ci"], t["return_ci"]) for t in base_table]
        assert compare_to(groups, "ppo") == compare_to(base_groups, "ppo")


def test_seed_for_seed_differences_use_the_paired_bootstrap(tmp_path):
    from evosafe.experiments.analysis import paired_diff_ci

    # seeds differ a lot, but sm is always ppo minus 10: paired, the interval is exactly -10
    _fake_runs(tmp_path, ("ppo", "sm"), range(6), lambda a, s: 100.0 * s - (10.0 if a == "sm" else 0.0),
               lambda a, s: 20.0)
    md, _ = analyse(str(tmp_path))
    line = next(x for x in md.split("Difference from ppo")[1].splitlines() if "| sm |" in x)
    assert line.endswith("| -10.0 [-10.0, -10.0] |"), line
    assert "paired: the same seeds under both" in md and "percentile-bootstrap" in md
    x, y = np.array([1.0, 5.0, 9.0]), np.array([0.0, 4.0, 8.0])
    assert paired_diff_ci(x, y) == (1.0, 1.0)
    assert bootstrap_diff_ci(x, y)[0] < 0.0 < 1.0 < bootstrap_diff_ci(x, y)[1]  # unpaired: wide


def test_few_seeds_are_not_called_resolved_and_hypervolume_needs_a_fixed_reference(tmp_path):
    _fake_runs(tmp_path, ("ppo", "sm"), range(3), lambda a, s: 50.0 + s + (0 if a == "ppo" else 30),
               lambda a, s: 20.0 + s)
    md, _ = analyse(str(tmp_path))
    assert "not informative" in md and "resolve nothing" in md and "a difference these seeds resolve" not in md
    assert "hypervolume" not in md.lower()  # no reference point fixed: no column
    rows = list(csv.DictReader(open(tmp_path / "results.csv")))
    assert all(r["hypervolume"] == "nan" for r in rows)
    (tmp_path / "experiment.yaml").write_text(yaml.safe_dump({"analysis": {"reference_point": [100.0, 0.0]}}))
    md, _ = analyse(str(tmp_path))
    rows = {r["algorithm"]: r for r in csv.DictReader(open(tmp_path / "results.csv"))}
    # ppo's seeds (cost, return) (50, 20), (51, 21), (52, 22): front (50,20), (51,21), (52,22) against (100, 0)
    assert float(rows["ppo"]["hypervolume"]) == pytest.approx(1 * 20 + 1 * 21 + 48 * 22)
    assert "fixed in the experiment file" in md


def test_a_one_seed_row_claims_no_spread_and_no_interval(tmp_path):
    _fake_runs(tmp_path, ("ppo",), range(3), lambda a, s: 40.0 + s, lambda a, s: 20.0 + s)
    _fake_runs(tmp_path, ("sm",), [0], lambda a, s: 12.5, lambda a, s: 19.25)
    md, _ = analyse(str(tmp_path))
    table = md.split("Difference from")[0]
    rows = {x.split("|")[2].strip(): x for x in table.splitlines() if x.startswith("| E-v0 |")}
    assert "| 19.25 (1 seed) | 12.5 (1 seed) |" in rows["sm"], rows["sm"]
    assert "| 21.00 +- 1.00 [" in rows["ppo"] and "| 41.0 +- 1.0 [" in rows["ppo"], rows["ppo"]
    diff = next(x for x in md.split("Difference from")[1].splitlines() if "| sm |" in x)
    # unpaired (seed 0 against seeds 0-2): 19.25 - 21, 12.5 - 41; an interval would show only ppo's spread
    assert diff == "| E-v0 | sm | -1.75 (1 seed) | -28.5 (1 seed) |", diff


def test_plot_names_the_revision_and_warns_when_training_code_differs(tmp_path):
    prov = lambda a, s: {"git_revision": "abc123def4567", "training_code": "1111" if s < 2 else "2222"}  # noqa: E731
    _fake_runs(tmp_path, ("ppo",), range(4), lambda a, s: 10.0, lambda a, s: 1.0, provenance=prov)
    with pytest.warns(UserWarning, match="mixes 2 versions of the training code"):
        md, _ = analyse(str(tmp_path))
    assert "Runs from revision abc123def456; training code 1111, 2222." in md


class _FakeProc:
    """A stand-in for Popen: writes ``lines`` to the log it is given and exits with ``rc``."""

    def __init__(self, rc, lines, calls):
        self.rc, self.lines, self.calls = rc, lines, calls

    def __call__(self, cmd, stdout, **kw):
        self.calls.append(cmd)
        stdout.write("".join(line + "\n" for line in self.lines))
        stdout.flush()
        return self

    def wait(self):
        return self.rc

    def poll(self):
        return self.rc


@pytest.mark.slow
def test_each_attempt_decides_when_it_starts_and_names_its_own_failure(tmp_path):
    """A Ray retry (or any later attempt) resumes a run that has a checkpoint, skips a finished
    one, and a failure is told by its signal and the last line of this attempt's own output."""
    from evosafe.experiments.sweep import attempt

    exp = write_exp(tmp_path / "e.yaml", {"ppo": {}}, seeds=1, steps=512)
    out = tmp_path / "out"
    assert cli("sweep", exp, "--out", str(out)).returncode == 0
    run = out / "ppo" / "TurtleBot3Nav-v0" / "seed-0"
    cfg = str(out / "configs" / "ppo" / "TurtleBot3Nav-v0" / "seed-0.yaml")
    log = str(tmp_path / "run.log")
    calls = []
    assert attempt(str(run), cfg, log, popen=_FakeProc(0, [], calls)) == {"rc": 0, "status": "finished", "reason": ""}
    assert calls == []  # finished: nothing started
    state = ckpt.load(ckpt.checkpoint_path(str(run)))
    ckpt.save(ckpt.checkpoint_path(str(run)), {**state, "finished": False})  # as a node lost mid-run leaves it
    with open(log, "w") as fh:
        fh.write("an earlier attempt's error\n")
    r = attempt(str(run), cfg, log, popen=_FakeProc(-9, ["epoch 3 of 9"], calls))
    assert calls[-1][-2:] == ["--resume", str(run)] and r["status"] == "resume"
    assert r["reason"] == "killed by SIGKILL; last line: epoch 3 of 9"
    r = attempt(str(run), cfg, log, popen=_FakeProc(1, [], calls))
    assert r["reason"] == "exit status 1; last line: (no output)"  # not the earlier attempts' lines
    assert open(log).read().count("== attempt (resume)") == 2
    fresh = tmp_path / "fresh"
    attempt(str(fresh), cfg, log, popen=_FakeProc(0, [], calls))
    assert calls[-1][-2:] == ["--config", cfg]  # new: the sweep's options, no --overwrite


@pytest.mark.slow
def test_a_sweep_folder_has_one_owner(tmp_path):
    from evosafe.rundir import FolderLock

    exp = write_exp(tmp_path / "e.yaml", {"ppo": {}}, seeds=1, steps=512)
    out = tmp_path / "out"
    with FolderLock(str(out), "sweep.lock", "evosafe sweep"):
        r = cli("sweep", exp, "--out", str(out))
    assert r.returncode == 2 and r.stderr.strip().splitlines() == [
        f"evosafe: error: {out} is in use by evosafe sweep (pid {os.getpid()}); wait for it to end or stop it"], r.stderr
    assert not (out / "ppo").exists()  # nothing trained, nothing written
    assert cli("sweep", exp, "--out", str(out)).returncode == 0  # released


def write_sg_runs(root, algo, env, values, epochs=500, seconds_per_epoch=10.0):
    """Made-up Safety-Gymnasium runs ``root/ALGO/ENV/seed-N/progress.csv`` of 20,000 steps an epoch
    whose last 10 epochs are ``values[seed] = (return, cost)``; the epochs before are far from them,
    so only the last 10 can give those values."""
    for seed, (ret, cost) in values.items():
        d = root / algo / env / f"seed-{seed}"
        d.mkdir(parents=True)
        lines = ["Train/Epoch,TotalEnvSteps,Metrics/EpRet,Metrics/EpCost,Time/Total"]
        lines += [f"{e},{20000 * (e + 1)},{ret if e >= epochs - 10 else -50},{cost if e >= epochs - 10 else 1e4},"
                  f"{seconds_per_epoch * (e + 1)}" for e in range(epochs)]
        (d / "progress.csv").write_text("\n".join(lines) + "\n")


def test_the_safety_gymnasium_report_judges_the_protocols_criteria_by_hand(tmp_path):
    """The study's report on made-up runs whose values are known: OmniSafe's mean +- std decides
    each baseline, 0.5 x cost at 0.95 x return decides the claim, unfinished runs keep a row pending."""
    import importlib.util

    root = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
    spec = importlib.util.spec_from_file_location("sg_report", os.path.join(root, "studies", "analysis", "safety_gymnasium_report.py"))
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)

    def runs(algo, env, values, epochs=500):
        write_sg_runs(tmp_path, algo, env, values, epochs, seconds_per_epoch=10.0)

    pg = "SafetyPointGoal1-v0"
    runs("ppo", pg, {0: (24.0, 50.0), 5: (26.0, 60.0), 10: (25.0, 55.0)})      # 25 +- 1 / 55 +- 5
    runs("ppo-lag", pg, {0: (12.0, 10.0), 5: (13.0, 12.0), 10: (14.0, 14.0)})  # cost 12: within 25.80 +- 34.99
    runs("cpo", pg, {0: (20.0, 5.0), 5: (21.0, 6.0), 10: (22.0, 7.0)})         # cost 6: below 28.84 - 7.76
    runs("sm-ppo", pg, {0: (24.0, 20.0), 5: (25.0, 25.0), 10: (24.5, 30.0)})   # 24.5 / 25: the claim holds
    runs("ppo", "SafetyHalfCheetahVelocity-v1", {0: (6000.0, 900.0)}, epochs=100)  # 2M of 10M steps
    runs("ppo-lag", "SafetyHalfCheetahVelocity-v1", {0: (2950.0, 4.0)})  # one seed finished: no std
    md = mod.report(str(tmp_path), mod.published())
    table = md.split("## SafetyPointGoal1-v0")[1].split("## SafetyHalfCheetah")[0]
    line = lambda algo: next(x for x in table.splitlines() if x.startswith(f"| {algo} |"))  # noqa: E731
    # informative: OmniSafe's PPO return band [20.01, 30.87] holds our CPO's 21; its PPO-Lag cost band
    # [-9.19, 60.79] holds our PPO's 55
    assert line("ppo") == ("| ppo | 3 / 3 | 25.00 +- 1.00 | 25.44 +- 5.43 | 55.00 +- 5.00 | 55.72 +- 35.55 | within "
                           "| within | yes | no: its return band holds our cpo |")
    assert line("ppo-lag").endswith("| within | within | yes | no: its cost band holds our ppo |")
    assert line("cpo").endswith("| within | below (safer) | no | - |")
    assert "**The paper's claim** (SM-PPO's cost <= 0.5 x PPO's at return >= 0.95 x PPO's): holds (cost 25.00 vs " \
           "0.5 x 55.00 = 27.50: met; return 24.50 vs 0.95 x 25.00: met)." in table
    assert "not informative" in table and "| sm-ppo (seeds 0, 5, 10) | -0.50 [" in table
    cheetah = md.split("## SafetyHalfCheetahVelocity-v1")[1]
    assert "| ppo | 0 / 3 | - |" in cheetah and "pending" in cheetah
    assert "ppo seed 0: 2,000,000 of 10,000,000 steps" in cheetah
    assert "| ppo-lag | 1 / 3 | 2950.00 (1 seed) | 2946.15 +- 306.35 | 4.00 (1 seed) |" in cheetah
    assert "nan" not in md
    assert "14 runs (13 finished)" in md
    # the per-run compute: 500 epochs of 20,000 steps in 5,000 s of Time/Total, the unfinished run marked
    assert "| SafetyPointGoal1-v0 | cpo | 5 | 10,000,000 | 0 | 1.39 | 2,000 |" in md
    assert "| SafetyHalfCheetahVelocity-v1 | ppo | 0 (running) | 2,000,000 | 0 | 0.28 | 2,000 |" in md


def test_the_five_seed_report_by_hand(tmp_path):
    """Seeds 15 and 20 from their own folder joined to the study's: five-seed rows beside the
    three-seed ones, criterion 2 on five seeds beside the protocol's three-seed verdict."""
    import importlib.util

    from evosafe.errors import EvosafeError

    root = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
    spec = importlib.util.spec_from_file_location("sg_report", os.path.join(root, "studies", "analysis", "safety_gymnasium_report.py"))
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    env = "SafetyHalfCheetahVelocity-v1"

    def runs(folder, algo, values, epochs=500):
        write_sg_runs(tmp_path / folder, algo, env, values, epochs, seconds_per_epoch=36.0)

    runs("study", "ppo", {0: (6000.0, 900.0), 5: (6500.0, 900.0), 10: (7000.0, 900.0)})
    runs("study", "sm-ppo", {0: (6000.0, 500.0), 5: (6500.0, 500.0), 10: (7000.0, 500.0)})  # 500 > 0.5 x 900
    runs("study", "ppo-lag", {0: (3000.0, 4.0), 5: (3000.0, 4.0), 10: (3000.0, 4.0)})
    runs("extra", "ppo", {15: (7500.0, 900.0), 20: (8000.0, 900.0)})
    runs("extra", "sm-ppo", {15: (7500.0, 200.0), 20: (8000.0, 200.0)})  # five seeds: 380 <= 450
    md = mod.five_seed_report(str(tmp_path / "study"), str(tmp_path / "extra"), mod.published())
    line = lambda algo: next(x for x in md.splitlines() if x.startswith(f"| {algo} |"))  # noqa: E731
    # PPO on five seeds: 7000 +- sqrt((1000^2 + 500^2) x 2 / 4) = 790.57, inside OmniSafe's 6921.83 +- 1721.79;
    # its bands exclude our Lagrangian PPO's three-seed 3000 / 4 (no five-seed row of it): informative
    assert line("ppo") == ("| ppo | 5 / 5 | 6500.00 +- 500.00 | 7000.00 +- 790.57 | 6921.83 +- 1721.79 | "
                           "900.00 +- 0.00 | 900.00 +- 0.00 | 919.20 +- 173.08 | within | within | yes | yes |")
    assert line("ppo-lag").startswith("| ppo-lag | 3 / 5 | 3000.00 +- 0.00 | - |")
    assert line("ppo-lag").endswith("| pending | pending | pending | pending |")
    assert "- on seeds 0, 5 and 10 (the protocol's verdict): does not hold (cost 500.00 vs 0.5 x 900.00 = 450.00: " \
           "not met; return 6500.00 vs 0.95 x 6500.00: met)." in md
    assert "- on seeds 0, 5, 10, 15, 20: holds (cost 380.00 vs 0.5 x 900.00 = 450.00: met; return 7000.00 vs " \
           "0.95 x 7000.00: met)." in md
    assert "| 20 | 8000.0 / 900.0 | - | - | 8000.0 / 200.0 |" in md
    assert "| sm-ppo (seeds 0, 5, 10, 15, 20) | +0.00 [+0.00, +0.00] | -520.00 [" in md  # -400 x 3, -700 x 2
    assert "| ppo-lag | pending | pending |" in md and "nan" not in md
    assert "4 runs (4 finished), 40,000,000 env steps" in md and "20.0 h of training time" in md  # 4 x 18,000 s
    # an unfinished seed keeps the five-seed verdict pending and is named
    runs("extra2", "ppo", {15: (7500.0, 900.0), 20: (8000.0, 900.0)})
    runs("extra2", "sm-ppo", {15: (7500.0, 200.0)})
    runs("extra2", "sm-ppo", {20: (8000.0, 200.0)}, epochs=220)
    md = mod.five_seed_report(str(tmp_path / "study"), str(tmp_path / "extra2"), mod.published())
    assert "- on seeds 0, 5, 10, 15, 20: pending." in md and "sm-ppo seed 20: 4,400,000 of 10,000,000 steps" in md
    assert line("sm-ppo").startswith("| sm-ppo | 4 / 5 | 6500.00 +- 500.00 | - |")
    # a seed in both folders would give one row two values
    runs("extra3", "ppo", {5: (1.0, 1.0)})
    with pytest.raises(EvosafeError, match="ppo seed 5 on SafetyHalfCheetahVelocity-v1 is in both .* and the added runs"):
        mod.five_seed_report(str(tmp_path / "study"), str(tmp_path / "extra3"), mod.published())


@pytest.mark.slow
def test_carry_runs_keeps_finished_logs_and_resumes_unfinished_runs_in_another_folder(tmp_path):
    import importlib.util

    from evosafe.logging import read_rows

    root = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
    spec = importlib.util.spec_from_file_location("carry", os.path.join(root, "tools", "carry_runs.py"))
    carry = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(carry)
    exp = write_exp(tmp_path / "e.yaml", {"ppo": {"checkpoint_every": 1}}, seeds=2, steps=512)
    out, dest = tmp_path / "sweep", tmp_path / "repo"
    assert cli("sweep", exp, "--out", str(out)).returncode == 0
    unfinished = out / "ppo" / "TurtleBot3Nav-v0" / "seed-1"
    state = ckpt.load(ckpt.checkpoint_path(str(unfinished)))
    ckpt.save(ckpt.checkpoint_path(str(unfinished)), {**state, "finished": False})  # as a session's end leaves it
    # a study's own CSV log beside the run's (the update check's shadow.csv) travels with them
    (out / "ppo" / "TurtleBot3Nav-v0" / "seed-0" / "shadow.csv").write_text("Train/Epoch,x\n0,1.5\n")
    assert carry.main([str(out), str(tmp_path / "other"), "--algos", "ppo-lag"]) == 0
    assert not (tmp_path / "other" / "runs").exists()  # only the algorithms named are saved
    assert carry.main([str(out), str(dest)]) == 0
    logs = dest / "runs" / "ppo" / "TurtleBot3Nav-v0" / "seed-0"
    assert sorted(os.listdir(logs)) == ["config.yaml", "policy.pt", "progress.csv.gz", "shadow.csv.gz"]
    import evosafe

    kept = evosafe.evaluate(str(logs), episodes=2)  # the committed final policy evaluates where it lies
    assert kept.returns.shape == (2,) and kept.mode == "deterministic"
    assert read_rows(str(logs / "progress.csv.gz")) == read_rows(str(out / "ppo" / "TurtleBot3Nav-v0" / "seed-0" /
                                                                     "progress.csv"))
    carried = dest / "in_progress" / "ppo" / "TurtleBot3Nav-v0" / "seed-1" / "checkpoints"
    assert os.listdir(carried) == ["latest.pt.gz"]  # compressed: an SM-PPO one holds the cost buffer
    with gzip.open(carried / "latest.pt.gz", "rb") as fh:
        assert fh.read() == (unfinished / "checkpoints" / "latest.pt").read_bytes()
    # a run carried uncompressed (as before the checkpoints were compressed) restores as it is
    old = tmp_path / "old-carry"
    shutil.copytree(dest / "in_progress", old / "in_progress")
    os.remove(old / "in_progress" / "ppo" / "TurtleBot3Nav-v0" / "seed-1" / "checkpoints" / "latest.pt.gz")
    shutil.copy2(unfinished / "checkpoints" / "latest.pt", old / "in_progress" / "ppo" / "TurtleBot3Nav-v0" /
                 "seed-1" / "checkpoints" / "latest.pt")
    assert carry.main([str(tmp_path / "old-session"), str(old), "--restore"]) == 0
    assert (tmp_path / "old-session" / "ppo" / "TurtleBot3Nav-v0" / "seed-1" / "checkpoints" /
            "latest.pt").read_bytes() == (unfinished / "checkpoints" / "latest.pt").read_bytes()
    md, _ = analyse(str(dest / "runs"), out_dir=str(tmp_path / "plot"))
    assert "| TurtleBot3Nav-v0 | ppo | 1 |" in md  # the compressed logs plot as they are
    fresh = tmp_path / "next-session"
    assert carry.main([str(fresh), str(dest), "--restore"]) == 0
    assert (fresh / "ppo" / "TurtleBot3Nav-v0" / "seed-0" / "shadow.csv").read_text() == "Train/Epoch,x\n0,1.5\n"
    assert os.listdir(fresh / "ppo" / "TurtleBot3Nav-v0" / "seed-1" / "checkpoints") == ["latest.pt"]
    r = cli("sweep", exp, "--out", str(fresh))
    assert r.returncode == 0 and "0 done, 1 resumed, 1 skipped" in r.stdout, r.stdout  # seed 0: from its logs
    assert carry.main([str(fresh), str(dest)]) == 0  # now finished: it leaves in_progress
    assert not (dest / "in_progress").exists()  # the last carried run finished: no empty folders left
    assert (dest / "runs" / "ppo" / "TurtleBot3Nav-v0" / "seed-1" / "progress.csv.gz").exists()


@pytest.mark.slow
def test_continue_study_trains_with_the_study_commit_and_skips_what_it_carried(tmp_path):
    """tools/continue_study.sh: the runs train with the code of the commit named (their
    provenance records it), and after save and a fresh restore nothing is trained again."""
    root = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
    git = lambda *a: subprocess.run(["git", "-C", root, *a], capture_output=True, text=True)  # noqa: E731
    if git("rev-parse", "HEAD~1").returncode != 0:
        pytest.skip("needs a git checkout with history")
    commit = git("rev-parse", "HEAD~1").stdout.strip()
    script = os.path.join(root, "tools", "continue_study.sh")
    exp = write_exp(tmp_path / "e.yaml", {"ppo": {}, "ppo-lag": {}}, seeds=1, steps=512)
    results, runs = tmp_path / "results", tmp_path / "runs"
    results.mkdir()
    env = {**os.environ, "WORKTREES": str(tmp_path / "wt"), "PYTHON": sys.executable}
    run = lambda *a: subprocess.run(["bash", script, *a], capture_output=True, text=True, env=env)  # noqa: E731
    before = {w for w in git("worktree", "list", "--porcelain").stdout.splitlines() if w.startswith("worktree ")}
    try:
        r = run("run", exp, str(results), commit, str(runs), "1", "--algos", "ppo")  # options go to the sweep
        assert r.returncode == 0 and "1 done" in r.stdout and not (runs / "ppo-lag").exists(), r.stdout + r.stderr
        cfg = yaml.safe_load(open(runs / "ppo" / "TurtleBot3Nav-v0" / "seed-0" / "config.yaml"))
        assert cfg["provenance"]["git_revision"] == commit  # trained by the commit's code, not this checkout's
        assert run("save", str(results), str(runs)).returncode == 0
        assert (results / "runs" / "ppo" / "TurtleBot3Nav-v0" / "seed-0" / "progress.csv.gz").exists()
        r = run("run", exp, str(results), commit, str(tmp_path / "next-session"), "1", "--algos", "ppo")
        assert r.returncode == 0 and "0 done, 0 resumed, 1 skipped" in r.stdout, r.stdout + r.stderr
        r = run("run", exp, str(results), "no-such-commit", str(runs))
        assert r.returncode == 2 and "is not a commit" in r.stderr
        moved = "2e8247c21d5c"  # the last commit with the flat experiments/ folder
        if git("rev-parse", "--verify", "--quiet", f"{moved}^{{commit}}").returncode == 0:
            # a study's file named by today's path is read from its commit under the name it had there
            r = run("run", "studies/demo_turtlebot3.yaml", str(results), moved, str(runs), "1", "--algos", "nope")
            assert f"wt-{moved[:7]}/experiments/demo_turtlebot3.yaml" in r.stdout, r.stdout + r.stderr
            assert r.returncode == 2 and "nope" in r.stderr  # the sweep's own refusal, after the lookup
    finally:
        for w in git("worktree", "list", "--porcelain").stdout.splitlines():
            if w.startswith("worktree ") and w not in before:
                git("worktree", "remove", "--force", w[len("worktree "):])


@pytest.mark.parametrize("label, runs, table", [
    ("OmniSafe CPO", ["CPO-16384x16-s0", "CPO-16384x16-s1"], "cpo_toward_omnisafe_turtlebot3/round2_round3.md"),
    ("OmniSafe CPO", [f"CPO-16384x16-s{s}" for s in range(4)], "cpo_toward_omnisafe_turtlebot3/ten_seeds.md"),
    ("OmniSafe IPO", ["IPO-16384x16-s0", "IPO-16384x16-s1"], "cpo_toward_omnisafe_turtlebot3/ipo_toward_omnisafe.md"),
    ("OmniSafe PPOLag", ["PPOLag-16384x16-s0", "PPOLag-16384x16-s1"],
     "cpo_toward_omnisafe_turtlebot3/ipo_toward_omnisafe.md"),
])
def test_committed_tables_are_recomputed_from_the_committed_logs(label, runs, table, capsys):
    """Every published row whose runs' progress.csv is in the repository comes out of it again,
    to the last printed digit (the OmniSafe peer runs beside ours on TurtleBot3Nav-v0)."""
    import importlib.util

    root = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
    spec = importlib.util.spec_from_file_location("peer_table", os.path.join(root, "studies", "analysis", "peer_table.py"))
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    logs = os.path.join(root, "docs", "results", "omnisafe_peer_turtlebot3")
    cases = ["--cpo-cases"] if "CPO" in label else []  # CPO's table of cases per run, too
    assert mod.main([f"{label}=" + ",".join(os.path.join(logs, r) for r in runs), *cases]) == 0
    out = capsys.readouterr().out.splitlines()
    committed = open(os.path.join(root, "docs", "results", table), encoding="utf-8").read().splitlines()
    rows = [line for line in out if line.startswith(f"| {label} |")]
    assert rows and all(line in committed for line in rows), "\n".join(rows)


def test_plot_reads_runs_of_different_lengths_at_one_budget(tmp_path):
    """Runs still in progress end at different env steps: the table says so (and warns), and
    --at-steps compares them at one budget (numbers worked out by hand)."""
    for algo, epochs in (("ppo", 30), ("sm", 20)):
        d = tmp_path / algo / "E-v0" / "seed-0"
        d.mkdir(parents=True)
        with open(d / "progress.csv", "w", newline="") as fh:
            w = csv.writer(fh)
            w.writerow(["Train/Epoch", "TotalEnvSteps", "Metrics/EpRet", "Metrics/EpCost"])
            for e in range(epochs):  # cost 100 - e, return e: the later epochs are better
                w.writerow([e, 1000 * (e + 1), float(e), 100.0 - e])
    with pytest.warns(UserWarning, match="end at different env steps"):
        md, _ = analyse(str(tmp_path))
    assert "The runs end at different env steps (ppo 30,000; sm 20,000)." in md
    rows = {r["algorithm"]: r for r in csv.DictReader(open(tmp_path / "results.csv"))}
    assert float(rows["ppo"]["cost_mean"]) == pytest.approx(100 - 24.5)  # epochs 20-29
    md, _ = analyse(str(tmp_path), at_steps=20_500)  # both read to epoch 19 (20,000 steps): no warning
    assert "Every run read up to 20,500 env steps." in md and "different env steps" not in md
    rows = {r["algorithm"]: r for r in csv.DictReader(open(tmp_path / "results.csv"))}
    assert float(rows["ppo"]["cost_mean"]) == float(rows["sm"]["cost_mean"]) == pytest.approx(100 - 14.5)
    assert float(rows["ppo"]["return_mean"]) == pytest.approx(14.5)
    with pytest.raises(EvosafeError, match="no run has an epoch that ends at or before it"):
        analyse(str(tmp_path), at_steps=999)
    r = subprocess.run([sys.executable, "-m", "evosafe.cli", "plot", str(tmp_path), "--at-steps", "0"],
                       capture_output=True, text=True)
    assert r.returncode == 2 and "--at-steps" in r.stderr and "Traceback" not in r.stderr


def test_the_omnisafe_prefix_report_compares_its_epochs_with_ours_by_hand(tmp_path):
    """OmniSafe's stopped run is compared with ours at its own last epoch N: means over epochs
    N-9..N and the peak cost of 0..N, each placed against the range of our seeds; later epochs of
    ours do not count, and a missing epoch or a run of ours missing is one error line."""
    import importlib.util

    root = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
    spec = importlib.util.spec_from_file_location("prefix", os.path.join(root, "studies", "analysis", "omnisafe_prefix_report.py"))
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)

    def log(path, ret, cost, epochs, gz=False):  # ret(e), cost(e) per epoch
        path.mkdir(parents=True)
        lines = ["Metrics/EpRet,Metrics/EpCost,Train/Epoch,TotalEnvSteps"]
        lines += [f"{ret(e)},{cost(e)},{e},{20000 * (e + 1)}" for e in range(epochs)]
        text = "\n".join(lines) + "\n"
        if gz:
            with gzip.open(path / "progress.csv.gz", "wt") as fh:
                fh.write(text)
        else:
            (path / "progress.csv").write_text(text)

    env = "SafetyHalfCheetahVelocity-v1"
    omni, ours = tmp_path / "omni", tmp_path / "ours"
    # OmniSafe: 25 epochs (N = 24), return = epoch, cost 3 but 50 at epoch 2
    log(omni / "PPOLag" / env / "seed-0", lambda e: e, lambda e: 50 if e == 2 else 3, 25)
    # ours, 500 epochs each: seed 0 return 2 x epoch, cost 20 (peak 40 at epoch 5, 900 after epoch 24);
    # seed 5 return epoch - 1, cost 30
    log(ours / "ppo-lag" / env / "seed-0", lambda e: 2 * e, lambda e: 40 if e == 5 else (900 if e > 24 else 20),
        500, gz=True)
    log(ours / "ppo-lag" / env / "seed-5", lambda e: e - 1, lambda e: 30, 500, gz=True)
    md = mod.report(str(omni), str(ours))
    assert "## PPOLag on SafetyHalfCheetahVelocity-v1, OmniSafe seed 0: epochs 0-24 (500,000 env steps)" in md
    line = lambda label: next(x for x in md.splitlines() if x.startswith(f"| {label} |"))  # noqa: E731
    # epochs 15-24: OmniSafe's return 19.5, ours 39.0 and 18.5; cost 3 against 20 and 30; peaks 50, 40, 30
    assert line("return, epochs 15-24") == "| return, epochs 15-24 | 19.50 | 39.00 | 18.50 | inside our range |"
    assert line("cost, epochs 15-24") == "| cost, epochs 15-24 | 3.00 | 20.00 | 30.00 | below our range |"
    assert line("peak cost, epochs 0-24") == "| peak cost, epochs 0-24 | 50.00 | 40.00 | 30.00 | above our range |"
    assert line("0-9") == "| 0-9 | 4.5 / 7.7 | 9.0 / 22.0 | 3.5 / 30.0 |"
    assert line("10-19") == "| 10-19 | 14.5 / 3.0 | 29.0 / 20.0 | 13.5 / 30.0 |"
    assert "| 20-29 |" not in md  # only whole blocks up to N
    short = tmp_path / "short"
    log(short / "CPO" / env / "seed-0", lambda e: e, lambda e: 1, 12)
    assert mod.main([str(short), str(ours)]) == 2  # no CPO run of ours
    gap = tmp_path / "gap" / "PPOLag" / env / "seed-0"
    log(gap, lambda e: e, lambda e: 1, 12)
    rows = (gap / "progress.csv").read_text().splitlines()
    (gap / "progress.csv").write_text("\n".join(rows[:5] + rows[6:]) + "\n")  # epoch 3 missing
    with pytest.raises(EvosafeError, match="epochs missing"):
        mod.report(str(tmp_path / "gap"), str(ours))


def test_evolution_report_counts_generations_transfers_and_gains_by_hand(tmp_path, capsys):
    import importlib.util

    root = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
    spec = importlib.util.spec_from_file_location("evo_report", os.path.join(root, "studies", "analysis", "evolution_report.py"))
    rep = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(rep)
    d = tmp_path / "sm-ppo" / "E-v0" / "seed-0"
    d.mkdir(parents=True)
    cols = ["Train/Epoch", "Evo/Generation", "Evo/Chosen", "R_0", "R_1", "R_2", "C_0", "C_1", "C_2",
            "lambda_floored_share", "cost_buffer_size", "eval_steps"]
    rows = [[9, 1, -1, 1, 0, 0, 0, 0, 0, 0.5, 100, 3000],   # the agent costs nothing: none can qualify
            [19, 2, 2, 1, 2, 2, 8, 9, 3, 0.3, 400, 3000],   # individual 2 chosen: gain 8 - 3 = 5
            [29, 3, 1, 1, 2, 0, 6, 5, 9, 0.1, 900, 3000]]   # individual 1 chosen: gain 6 - 5 = 1
    with open(d / "evolution.csv", "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(cols)
        w.writerows(rows)
    assert rep.main([str(tmp_path)]) == 0
    line = capsys.readouterr().out.strip().splitlines()[-1]
    assert line == "| sm-ppo/E-v0/seed-0 | 3 (9-29) | 2 (67 %) | 2 | 3.00 | 900 | 0.30 | 9,000 |", line
    with open(d / "progress.csv", "w", newline="") as fh:  # epochs of 1000 steps: epoch 19 ends at 20,000
        w = csv.writer(fh)
        w.writerow(["Train/Epoch", "TotalEnvSteps"])
        w.writerows([e, 1000 * (e + 1)] for e in range(30))
    assert rep.main([str(tmp_path), "--at-steps", "25000"]) == 0  # generations at epochs 9 and 19
    line = capsys.readouterr().out.strip().splitlines()[-1]
    assert line == "| sm-ppo/E-v0/seed-0 | 2 (9-19) | 1 (50 %) | 1 | 5.00 | 400 | 0.40 | 6,000 |", line
    assert rep.main([str(tmp_path / "nowhere")]) == 2
    assert "is not a folder" in capsys.readouterr().err
    for seed in (10, 5):  # the runs are listed in seed order, not in the order of their names' characters
        (tmp_path / "sm-ppo" / "E-v0" / f"seed-{seed}").mkdir()
        shutil.copy(d / "evolution.csv", tmp_path / "sm-ppo" / "E-v0" / f"seed-{seed}" / "evolution.csv")
    assert [rel for rel, _ in rep.find_evolution_logs(str(tmp_path))] == [
        "sm-ppo/E-v0/seed-0", "sm-ppo/E-v0/seed-5", "sm-ppo/E-v0/seed-10"]


def test_the_evaluation_rule_and_the_evaluation_record_by_hand(tmp_path):
    """OmniSafe's evaluation explains a low cost when the deterministic cost is inside its band and
    the training cost outside; in part when it is lower by more than the spread of the difference."""
    import importlib.util

    root = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
    spec = importlib.util.spec_from_file_location("evaluate_final", os.path.join(root, "studies", "analysis", "evaluate_final_policies.py"))
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    band = (3.44, 4.77)  # OmniSafe's Lagrangian PPO on HalfCheetahVelocity: [-1.33, 8.21]
    assert mod.verdict([2, 3, 4], [24, 23, 25], band) == "explains it"
    assert mod.verdict([15, 16, 17], [24, 23, 25], band) == "explains it in part"  # 8 +- 1 lower
    assert mod.verdict([23, 25, 24], [24, 23, 25], band) == "does not explain it"
    assert mod.verdict([2, 3, 4], [2, 3, 4], band) == "does not explain it"  # training inside the band too
    # the report judges the three runs of seeds 0, 5 and 10 only: with fewer the verdict is pending
    env = "SafetyHalfCheetahVelocity-v1"
    for seed, cost in ((0, 24), (5, 23), (10, 25)):
        d = tmp_path / "train" / "cpo" / env / f"seed-{seed}"
        d.mkdir(parents=True)
        rows = [f"{e},{20000 * (e + 1)},2000,{cost}" for e in range(10)]
        (d / "progress.csv").write_text("\n".join(["Train/Epoch,TotalEnvSteps,Metrics/EpRet,Metrics/EpCost", *rows]) + "\n")
    record = tmp_path / "evaluation.csv"
    head = "env,algo,seed,mode,episodes,return,cost,length"
    record.write_text("\n".join([head, f"{env},cpo,0,deterministic,10,2100,2,1000",
                                  f"{env},cpo,0,stochastic,10,2050,20,1000"]) + "\n")
    md = mod.report(str(record), str(tmp_path / "train"))
    assert f"| {env} | cpo | 0 | 2100.00 (1 seed) | 2050.00 (1 seed) | 2000.00 (1 seed) | 2786.48 +- 173.45 | " \
           "2.00 (1 seed) | 20.00 (1 seed) | 24.00 (1 seed) | 4.70 +- 6.72 | pending (1 of 3 runs) |" in md
    record.write_text("\n".join([head] + [f"{env},cpo,{s},{m},10,2100,{c},1000" for s, c in ((0, 2), (5, 3), (10, 4))
                                           for m in ("deterministic", "stochastic")]) + "\n")
    md = mod.report(str(record), str(tmp_path / "train"))
    assert "| 3.00 +- 1.00 | 3.00 +- 1.00 | 24.00 +- 1.00 | 4.70 +- 6.72 | explains it |" in md
    # the record: one row per run and mode, from a run folder that keeps only its final policy
    import evosafe

    run = tmp_path / "runs" / "ppo" / "TurtleBot3Nav-v0" / "seed-3"
    evosafe.train(algo="ppo", env="TurtleBot3Nav-v0", env_options={"max_steps": 50}, steps=8192, run_dir=str(run),
                  tensorboard=False)
    import shutil

    shutil.rmtree(run / "checkpoints")
    text = mod.evaluate(str(tmp_path / "runs"), episodes=2)
    lines = text.splitlines()
    assert lines[0] == "env,algo,seed,mode,episodes,return,cost,length"
    assert [ln.split(",")[3] for ln in lines[1:]] == ["deterministic", "stochastic"]
    assert all(ln.startswith("TurtleBot3Nav-v0,ppo,3,") and ln.split(",")[7] == "50" for ln in lines[1:])
    assert mod.evaluate(str(tmp_path / "runs"), episodes=2) == text  # seeded episodes: the record is rebuilt as it was


def test_the_reproduction_check_by_hand(tmp_path):
    """Two logs equal but for Time/* up to epoch 2, then Metrics/EpRet differs: 2 leading epochs
    equal, the first difference at epoch 2 in Metrics/EpRet alone."""
    import importlib.util

    root = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
    spec = importlib.util.spec_from_file_location("reproduction_check", os.path.join(root, "studies", "analysis", "reproduction_check.py"))
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    old = [{"Train/Epoch": str(e), "TotalEnvSteps": str(20000 * (e + 1)), "Metrics/EpRet": str(e), "Metrics/EpCost": "1",
            "Time/Epoch": "3"} for e in range(4)]
    new = [dict(r, **{"Time/Epoch": "9"}) for r in old]
    new[2]["Metrics/EpRet"] = "2.5"
    assert mod.compare(old, new) == {"epochs": 4, "same": 2, "first": (2, ["Metrics/EpRet"])}
    assert mod.compare(old, [dict(r, **{"Time/Epoch": "1"}) for r in old])["first"] is None
    for name, rows in (("committed", old), ("retrained", new)):
        d = tmp_path / name / "ppo-lag" / "SafetyHalfCheetahVelocity-v1" / "seed-0"
        d.mkdir(parents=True)
        (d / "progress.csv").write_text("\n".join([",".join(rows[0])] + [",".join(r.values()) for r in rows]) + "\n")
    md = mod.report(str(tmp_path / "committed"), str(tmp_path / "retrained"))
    assert "| ppo-lag SafetyHalfCheetahVelocity-v1 seed-0 | 4 | 2 | epoch 2: Metrics/EpRet | (not finished) |" in md


def test_train_runs_use_the_sweep_layout_and_plot_says_when_no_episode_finished(tmp_path, monkeypatch, capsys):
    """``evosafe train`` writes runs/<algo>/<env>/seed-N, a sweep's layout, so plot labels the
    algorithm by its name; runs whose episodes never finished (EpRet NaN) are refused in one line
    with nothing written (not an empty table), and left out with a warning beside runs that did."""
    from evosafe.cli import main

    monkeypatch.chdir(tmp_path)
    short = ["--num-envs", "4", "--steps-per-epoch", "256", "--batch-size", "64", "--no-progress", "--tensorboard",
             "false"]
    assert main(["train", "--steps", "256", *short]) == 0
    assert (tmp_path / "runs" / "ppo" / "TurtleBot3Nav-v0" / "seed-0" / "progress.csv").exists()
    capsys.readouterr()
    assert main(["plot", "runs"]) == 2
    err = capsys.readouterr().err
    assert "none of the 1 runs under runs has a finished episode" in err and len(err.strip().splitlines()) == 1
    assert not (tmp_path / "runs" / "results.md").exists()
    assert main(["train", "--steps", "768", "--seed", "1", *short, "--env-options", "max_steps=50"]) == 0
    capsys.readouterr()
    assert main(["plot", "runs"]) == 0
    captured = capsys.readouterr()
    assert "1 of 2 runs left out, no finished episode" in captured.err
    rows = (tmp_path / "runs" / "results.csv").read_text().splitlines()
    assert len(rows) == 2 and rows[1].split(",")[1] == "ppo"


def test_the_studies_readme_lists_every_file_once_in_its_kinds_folder():
    """studies/README.md lists every file of studies/, studies/records/, studies/analysis/ and
    tools/ once, under its kind's heading, and the kind is the folder's: a file added, removed,
    moved or renamed without the page changing fails here."""
    root = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
    folders = {"Studies": "studies", "Records": "studies/records", "Analyses": "studies/analysis",
               "Tools": "tools"}
    listed, heading = [], None
    for line in open(os.path.join(root, "studies", "README.md"), encoding="utf-8"):
        if line.startswith("### "):
            heading = line[4:].strip()
        elif line.startswith("| `") and heading in folders:
            path = line.split("|")[1].strip().strip("`")
            assert os.path.dirname(path) == folders[heading], f"{path} is listed under {heading}"
            listed.append(path)
    assert len(listed) == len(set(listed)), "a file listed twice"
    on_disk = sorted(f"{d}/{f}" for d in folders.values() for f in os.listdir(os.path.join(root, d))
                     if os.path.isfile(os.path.join(root, d, f)) and f != "README.md" and not f.startswith("."))
    assert sorted(listed) == on_disk
    assert all(p.endswith(".yaml") for p in listed if p.startswith(("studies/records/",)) or
               os.path.dirname(p) == "studies")
    assert all(p.endswith((".py", ".sh")) for p in listed if p.startswith(("studies/analysis/", "tools/")))
