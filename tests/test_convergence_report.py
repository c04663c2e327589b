"""studies/analysis/convergence_report.py: tail slopes and the criterion, on curves worked out by hand."""

import csv
import importlib.util
import os

import pytest

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def load():
    spec = importlib.util.spec_from_file_location("convergence_report",
                                                  os.path.join(ROOT, "studies", "analysis", "convergence_report.py"))
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def write_run(path, ret, cost):
    path.mkdir(parents=True)
    with open(path / "progress.csv", "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(["Epoch", "TotalEnvSteps", "Metrics/EpRet", "Metrics/EpCost"])
        for k in range(1, 21):
            w.writerow([k, 1000 * k, ret(k), cost(k)])


def test_slopes_over_the_last_tenth_and_the_criterion(tmp_path):
    mod = load()
    # seed 0: return 2k, cost 100 - k; seed 1: return 2k + 4, cost 100 - 3k. Mean curves: return
    # 2k + 2 (slope 2 per 1000 steps = 2000 per million), cost 100 - 2k (-2000 per million). The
    # last 10 % of 20,000 steps holds epochs 18, 19 and 20.
    write_run(tmp_path / "ppo" / "E" / "seed-0", lambda k: 2 * k, lambda k: 100 - k)
    write_run(tmp_path / "ppo" / "E" / "seed-1", lambda k: 2 * k + 4, lambda k: 100 - 3 * k)
    runs = [r for r in mod.find_runs(str(tmp_path)) if r["algo"] == "ppo"]
    s = mod.tail_slopes(runs)
    assert s["epochs"] == 3 and s["steps"] == 20000
    assert s["return"] == pytest.approx(2000.0) and s["cost"] == pytest.approx(-2000.0)
    # SM-PPO at half PPO's cost (last 10 epochs, 11..20: PPO return mean 2*15.5+2 = 33, cost
    # 100 - 2*15.5 = 69) and 0.95 x its return: the criterion holds, exactly at both bounds.
    for seed in (0, 1):
        write_run(tmp_path / "sm-ppo" / "E" / f"seed-{seed}", lambda k: 0.95 * 33, lambda k: 34.5)
    text = mod.report([("t", str(tmp_path))], ["ppo", "sm-ppo"])
    assert "| t | ppo | 2 | 20,000 | 3 | +2000.00 | -2000.0 | 33.00 | 69.0 |" in text
    assert "cost <= 34.5 at return >= 31.35: **holds**" in text
    other = tmp_path / "other"
    write_run(other / "ppo" / "E" / "seed-0", lambda k: 2 * k, lambda k: 100 - k)
    write_run(other / "ppo" / "E" / "seed-1", lambda k: 2 * k + 4, lambda k: 100 - 3 * k)
    for seed in (0, 1):  # a little above half PPO's cost: it does not
        write_run(other / "sm-ppo" / "E" / f"seed-{seed}", lambda k: 0.95 * 33, lambda k: 35.0)
    assert "cost <= 34.5 at return >= 31.35: **does not hold** (cost ratio 0.51" in \
        mod.report([("t", str(other))], ["ppo", "sm-ppo"])
