"""`evosafe tune`: the search space's checks, a tiny search end to end, restart after SIGKILL,
the front's ranking by hand, the export, the plot of a tune folder."""

import csv
import os
import signal
import subprocess
import sys
import time

import numpy as np
import pytest
import yaml

from evosafe.errors import EvosafeError
from evosafe.experiments.spec import load_experiment
from evosafe.experiments.tune import default_parallel_trials, load_tune, open_study, rank_front
from evosafe.rundir import FolderLock

TINY = {"num_envs": 4, "steps_per_epoch": 256, "batch_size": 128, "update_iters": 1, "tensorboard": False,
        "env_options": {"max_steps": 64}, "cost_limit": 5.0, "evo_every": 2, "sens_batch": 8, "eval_episodes": 1,
        "population": 2, "checkpoint_every": 1}
SPACE = {"mut_std": {"log_uniform": [1.0e-5, 1.0e-1]}, "population": {"int": [1, 3]},
         "eval_stochastic": {"choice": [False, True]}}


def write(path, search=SPACE, seeds=(1000,), steps=1536, algorithms=None, tune=None, common=TINY, **extra):
    spec = {"name": "tiny_tune", "env": "TurtleBot3Nav-v0", "seeds": list(seeds), "steps": steps, "common": common,
            "algorithms": algorithms or {"sm-ppo": {}, "ppo": {}}, "search": search,
            "tune": {"algorithm": "sm-ppo", **(tune or {"trials": 3, "startup_trials": 2})}, **extra}
    path.write_text(yaml.safe_dump(spec))
    return str(path)


def cli(*args, **kw):
    return subprocess.run([sys.executable, "-m", "evosafe.cli", *args], capture_output=True, text=True, **kw)


def read_csv(path):
    with open(path, newline="") as fh:
        return list(csv.DictReader(fh))


def mtimes(root):
    return {os.path.join(d, f): os.stat(os.path.join(d, f)).st_mtime_ns
            for d, _, fs in os.walk(root) for f in fs if f in ("progress.csv", "latest.pt")}


@pytest.mark.parametrize("search, message", [
    ({}, "search must map option names"),
    ({"mut_sdt": {"uniform": [0, 1]}}, "unknown option 'mut_sdt'"),
    ({"seed": {"int": [0, 3]}}, "seed says what is run"),
    ({"mut_std": {"uniform": [0.1, 0.01]}}, "low must be below high"),
    ({"mut_std": {"log_uniform": [0.0, 0.1]}}, "log_uniform needs low > 0"),
    ({"mut_std": {"uniform": [0.1]}}, "needs [low, high]"),
    ({"mut_std": {"normal": [0, 1]}}, "must be one of {kind: args}"),
    ({"population": {"uniform": [1.0, 3.0]}}, "is an integer option"),
    ({"mut_std": {"int": [1, 3]}}, "is a float option"),
    ({"population": {"int": [0, 3]}}, "population = 0 is not a valid setting"),
    ({"transfer_tau": {"uniform": [0.5, 1.5]}}, "transfer_tau = 1.5 is not a valid setting"),
    ({"activation": {"choice": ["tanh", "gelu"]}}, "activation = 'gelu' is not a valid setting"),
    ({"eval_stochastic": {"choice": []}}, "non-empty list"),
    ({"eval_stochastic": {"uniform": [0, 1]}}, "is not numeric"),
])
def test_bad_search_spaces_are_one_line_errors_before_anything_runs(tmp_path, search, message):
    path = write(tmp_path / "e.yaml", search=search)
    with pytest.raises(EvosafeError) as e:
        load_tune(path)
    assert message in str(e.value) and "\n" not in str(e.value)


@pytest.mark.slow
def test_a_bad_search_space_on_the_command_line_writes_nothing(tmp_path):
    out = tmp_path / "out"
    for search in ({"population": {"int": [0, 3]}}, {"mut_sdt": {"uniform": [0, 1]}}):
        r = cli("tune", write(tmp_path / "e.yaml", search=search), "--out", str(out))
        assert r.returncode == 2 and "Traceback" not in r.stderr and len(r.stderr.strip().splitlines()) == 1
        assert "search:" in r.stderr and not out.exists()


def test_tune_options_are_checked(tmp_path):
    with pytest.raises(EvosafeError, match="name the entry of algorithms"):
        path = write(tmp_path / "e.yaml")
        data = yaml.safe_load(open(path))
        del data["tune"]["algorithm"]
        (tmp_path / "e.yaml").write_text(yaml.safe_dump(data))
        load_tune(path)
    for tune, message in [({"sampler": "cmaes"}, "sampler must be one of"), ({"algorithm": "cpo"}, "is not one of"),
                          ({"trials": 0}, "trials must be an integer >= 1"), ({"trails": 3}, "unknown key(s) trails")]:
        with pytest.raises(EvosafeError) as e:
            load_tune(write(tmp_path / "e.yaml", tune=tune))
        assert message in str(e.value)
    r = cli("tune", write(tmp_path / "e.yaml"), "--trials", "0", "--out", str(tmp_path / "o"))
    assert r.returncode == 2 and "--trials: 0 is not an integer >= 1" in r.stderr


def test_parallel_trials_fill_the_workers():
    assert default_parallel_trials(2, 3) == 2  # 6 runs on 2 workers
    assert default_parallel_trials(1, 3) == 1
    assert default_parallel_trials(4, 2) == 2
    assert default_parallel_trials(2, 1) == 2
    assert default_parallel_trials(16, 3) == 16


def at_convergence_by_hand(progress, last_k=10):
    rows = read_csv(progress)[-last_k:]
    return np.mean([float(r["Metrics/EpRet"]) for r in rows]), np.mean([float(r["Metrics/EpCost"]) for r in rows])


@pytest.mark.slow
def test_tiny_search_end_to_end_then_extend_plot_and_export(tmp_path):
    path = write(tmp_path / "e.yaml", seeds=(1000, 1001))
    out = tmp_path / "out"
    r = cli("tune", path, "--out", str(out), "--workers", "2")
    assert r.returncode == 0, r.stdout + r.stderr
    rows = read_csv(out / "trials.csv")
    assert [int(t["trial"]) for t in rows] == [0, 1, 2] and all(t["state"] == "COMPLETE" for t in rows)
    for t in rows:  # the objectives are the seeds' means at convergence, read here by hand
        folder = out / "trials" / f"trial-{int(t['trial']):04d}" / "sm-ppo" / "TurtleBot3Nav-v0"
        per_seed = [at_convergence_by_hand(folder / f"seed-{s}" / "progress.csv") for s in (1000, 1001)]
        assert float(t["return_seed1000"]) == pytest.approx(per_seed[0][0], rel=1e-5)
        assert float(t["cost_seed1001"]) == pytest.approx(per_seed[1][1], rel=1e-5)
        assert float(t["return_mean"]) == pytest.approx(np.mean([p[0] for p in per_seed]), rel=1e-5)
        assert float(t["cost_mean"]) == pytest.approx(np.mean([p[1] for p in per_seed]), rel=1e-5)
        cfg = yaml.safe_load(open(folder / "seed-1000" / "config.yaml"))
        assert cfg["population"] == int(t["population"]) and cfg["mut_std"] == pytest.approx(float(t["mut_std"]))
        assert cfg["eval_stochastic"] == (t["eval_stochastic"] == "True") and cfg["evolve"] == "safety"
        last = read_csv(folder / "seed-1000" / "progress.csv")[-1]
        assert int(t["env_steps"]) == 2 * 1536 + int(t["eval_steps"]) and int(t["eval_steps"]) > 0
        assert int(t["train_steps"]) == 2 * int(last["TotalEnvSteps"])
    pts = [(float(t["cost_mean"]), float(t["return_mean"])) for t in rows]
    for t, (c, ret) in zip(rows, pts):  # on_front: no other trial at least as good in both and better in one
        dominated = any(c2 <= c and r2 >= ret and (c2, r2) != (c, ret) for c2, r2 in pts)
        assert int(t["on_front"]) == (not dominated)
    ref = read_csv(out / "reference.csv")
    assert [(x["algorithm"], int(x["seed"])) for x in ref] == [("ppo", 1000), ("ppo", 1001)]
    by_hand = at_convergence_by_hand(out / "reference" / "ppo" / "TurtleBot3Nav-v0" / "seed-1001" / "progress.csv")
    assert float(ref[1]["return"]) == pytest.approx(by_hand[0], rel=1e-5)

    before = mtimes(out)
    r = cli("tune", path, "--out", str(out))
    assert r.returncode == 0 and "3 trials complete" in r.stdout
    assert mtimes(out) == before  # nothing recomputed
    r = cli("tune", path, "--out", str(out), "--trials", "4", "--parallel-trials", "1")
    assert r.returncode == 0 and "4 trials complete" in r.stdout
    assert {k: v for k, v in mtimes(out).items() if k in before} == before  # only trial 3 is new
    assert len(read_csv(out / "trials.csv")) == 4

    r = cli("plot", str(out))
    assert r.returncode == 0, r.stderr
    md = (out / "tune.md").read_text()
    assert "4 complete trials" in md and "Reference ppo on the same seeds" in md and "| mut_std |" in md
    assert (out / "tune-TurtleBot3Nav-v0.png").stat().st_size > 10_000

    r = cli("tune", path, "--out", str(out), "--export-best", "2")
    assert r.returncode == 0, r.stderr
    study = open_study(str(out), create=False)
    front = {int(t["trial"]) for t in read_csv(out / "trials.csv") if t["on_front"] == "1"}
    exported = sorted(p for p in os.listdir(out / "best") if p.startswith("trial-"))
    assert 1 <= len(exported) <= 2 and {int(p[6:10]) for p in exported} <= front
    for name in exported:
        exp = load_experiment(str(out / "best" / name))
        trial = study.trials[int(name[6:10])]
        (algo, over), = [(a, o) for a, o in exp.algorithms.items() if a != "ppo"]
        assert over == {**trial.params, "algo": "sm-ppo"} and algo == f"sm-ppo-trial-{trial.number:04d}"
        assert exp.seeds == [1000, 1001] and exp.steps == 1536 and "ppo" in exp.algorithms
    assert len(load_experiment(str(out / "best" / "front.yaml")).algorithms) == len(exported) + 1

    changed = write(tmp_path / "e2.yaml", seeds=(1000, 1001), search={**SPACE, "lambda_max": {"log_uniform": [1e-3, 1e-1]}})
    r = cli("tune", changed, "--out", str(out))
    assert r.returncode == 2 and "holds a study of another experiment" in r.stderr


@pytest.mark.slow
def test_the_figure_draws_the_cost_limits_the_runs_trained_under(tmp_path):
    """No common limit: the searched algorithm sets its own, the reference keeps the default (25)."""
    common = {k: v for k, v in TINY.items() if k != "cost_limit"}
    path = write(tmp_path / "e.yaml", steps=512, common=common, algorithms={"sm-ppo": {"cost_limit": 5.0}, "ppo": {}},
                 search={"mut_std": {"log_uniform": [1.0e-5, 1.0e-1]}}, tune={"trials": 1, "startup_trials": 1})
    out = tmp_path / "out"
    assert cli("tune", path, "--out", str(out)).returncode == 0
    r = cli("plot", str(out))
    assert r.returncode == 0, r.stderr
    assert "Cost limit of the runs (their config.yaml): 5 (sm-ppo); 25 (ppo)." in (out / "tune.md").read_text()


def trial_params(out):
    study = open_study(str(out), create=False)
    return [(t.number, t.state.name, t.params) for t in study.trials]


@pytest.mark.slow
def test_killed_search_continues_the_same_study_and_asks_what_an_uninterrupted_one_would(tmp_path):
    # three trials, one seed, one worker, one trial at a time: a run takes several checkpointed epochs
    path = write(tmp_path / "e.yaml", steps=256 * 10, algorithms={"sm-ppo": {}})
    straight = tmp_path / "straight"
    r = cli("tune", path, "--out", str(straight), "--workers", "1", "--parallel-trials", "1")
    assert r.returncode == 0, r.stderr

    out = tmp_path / "out"
    proc = subprocess.Popen([sys.executable, "-m", "evosafe.cli", "tune", path, "--out", str(out), "--workers", "1",
                             "--parallel-trials", "1"], stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                            start_new_session=True)
    progress = out / "trials" / "trial-0001" / "sm-ppo" / "TurtleBot3Nav-v0" / "seed-1000" / "progress.csv"
    deadline = time.time() + 180
    while time.time() < deadline and not (progress.exists() and len(progress.read_text().splitlines()) >= 4):
        time.sleep(0.01)
    os.killpg(proc.pid, signal.SIGKILL)  # the search and the run it was training
    proc.wait()
    states = [s for _, s, _ in trial_params(out)]
    assert states == ["COMPLETE", "RUNNING"], states
    done_before = mtimes(out / "trials" / "trial-0000")

    r = cli("tune", path, "--out", str(out), "--workers", "1", "--parallel-trials", "1")
    assert r.returncode == 0, r.stderr
    assert "1 resumed" in r.stdout  # trial 1's interrupted run continued from its checkpoint
    assert mtimes(out / "trials" / "trial-0000") == done_before
    assert trial_params(out) == trial_params(straight)  # same trials, same parameters, all complete
    a, b = read_csv(out / "trials.csv"), read_csv(straight / "trials.csv")
    assert [(x["return_mean"], x["cost_mean"]) for x in a] == [(x["return_mean"], x["cost_mean"]) for x in b]


def test_one_search_per_folder(tmp_path):
    path = write(tmp_path / "e.yaml")
    out = tmp_path / "out"
    out.mkdir()
    with FolderLock(str(out), "tune.lock", "evosafe tune"):
        r = cli("tune", path, "--out", str(out))
    assert r.returncode == 2 and f"is in use by evosafe tune (pid {os.getpid()})" in r.stderr
    assert sorted(os.listdir(out)) == ["tune.lock"]


@pytest.mark.slow
@pytest.mark.xdist_group("ray")  # make test runs the Ray tests one after another, on one worker
def test_ray_backend_runs_a_trial(tmp_path):
    path = write(tmp_path / "e.yaml", algorithms={"sm-ppo": {}}, tune={"trials": 1})
    out = tmp_path / "out"
    r = cli("tune", path, "--out", str(out), "--backend", "ray", "--workers", "1")
    assert r.returncode == 0, r.stdout + r.stderr
    assert read_csv(out / "trials.csv")[0]["state"] == "COMPLETE"


def test_front_ranking_by_hand():
    import optuna
    from optuna.distributions import FloatDistribution

    study = optuna.create_study(directions=["maximize", "minimize"])
    # (return, cost): A, B, C, D on the front; E dominated by A
    points = {"A": (10, 5), "B": (8, 2), "C": (12, 9), "D": (7, 1), "E": (9, 6)}
    for i, (ret, cost) in enumerate(points.values()):
        study.add_trial(optuna.trial.create_trial(params={"x": float(i)}, distributions={"x": FloatDistribution(0, 10)},
                                                  values=[ret, cost]))
    name = {t.number: k for t, k in zip(study.trials, points)}
    reference = [{"algorithm": "ppo", "seed": 0, "return": 9.0, "cost": 20.0},
                 {"algorithm": "ppo", "seed": 1, "return": 9.0, "cost": 10.0}]
    ranked = rank_front(study, reference, 0.95, "ppo")
    # floor 0.95 x 9 = 8.55: A and C qualify, A costs less. Then by exclusive hypervolume against
    # the reference point (20, 7): total 70; without C 48 (22), without B 67 (3), without D 70 (0).
    assert [name[t.number] for t, _ in ranked] == ["A", "C", "B", "D"]
    assert "lowest cost with return >= 0.95 x ppo (8.55)" in ranked[0][1]
    assert [why for _, why in ranked[1:]] == ["hypervolume contribution 22", "hypervolume contribution 3",
                                              "hypervolume contribution 0"]
    # without a reference algorithm, the front by contribution alone: reference point (9, 7), total
    # 15; without A 7 (8), without B 12 (3), C and D 0 each (ties keep the front's cost order)
    assert [name[t.number] for t, _ in rank_front(study, [], 0.95, None)] == ["A", "B", "D", "C"]


@pytest.mark.slow
def test_a_torn_or_damaged_journal_is_repaired_or_refused_never_appended_to(tmp_path):
    """A kill mid-write leaves the journal's last record cut: the search drops it (it recorded
    nothing complete), plot and export ask for that first; any other bad line is one line naming
    it, and the journal is left as it was."""
    import shutil

    from evosafe.experiments.tune.journal import check_journal

    src = os.path.join(os.path.dirname(__file__), "..", "docs", "results", "tune_sm_ppo_turtlebot3")
    out = tmp_path / "study"
    shutil.copytree(src, out)
    journal = out / "study.journal"
    whole = journal.read_bytes()
    journal.write_bytes(whole + b'{"op_code":5,"worker_id":"2258fc2e-18')  # cut mid-record
    r = cli("plot", str(out))
    assert r.returncode == 2 and "cut by a kill mid-write" in r.stderr and len(r.stderr.strip().splitlines()) == 1
    note = check_journal(str(journal), repair=True)
    assert "dropped its last record" in note and journal.read_bytes() == whole
    assert len([t for t in open_study(str(out), create=False).trials if t.state.name == "COMPLETE"]) == 40
    journal.write_bytes(whole + b"garbage appended\n")
    r = cli("plot", str(out))
    lineno = whole.count(b"\n") + 1
    assert r.returncode == 2 and f"line {lineno} is not an Optuna journal record" in r.stderr, r.stderr
    assert len(r.stderr.strip().splitlines()) == 1 and journal.read_bytes() == whole + b"garbage appended\n"
    r = cli("tune", os.path.join(os.path.dirname(__file__), "..", "studies", "tune_sm_ppo_turtlebot3.yaml"),
            "--out", str(out))
    assert r.returncode == 2 and "is not an Optuna journal record" in r.stderr  # refused before any trial runs
    assert journal.read_bytes() == whole + b"garbage appended\n"
