"""Run directories written before the configuration was sectioned (issue #15) still load, evaluate
and resume. ``tests/data/runs-44d3b4a`` holds two tiny runs trained by evosafe at commit 44d3b4a:
an SM-PPO run (its ``evolution.csv`` has the old column names) and a CPO run (its
``config.yaml`` gives the trust region as ``target_kl``)."""

import csv
import os
import shutil

import pytest

import evosafe
from evosafe.algos import ALGOS
from evosafe.config import ALGO_NAMES, EVOLVE_NAMES, make_config
from evosafe.evolution import OPERATORS
from evosafe.logging import read_rows
from evosafe.trainer import load_run_config

DATA = os.path.join(os.path.dirname(__file__), "data", "runs-44d3b4a")


@pytest.fixture
def old_runs(tmp_path):
    shutil.copytree(DATA, tmp_path / "runs")
    return tmp_path / "runs"


def test_the_option_lists_name_the_registries():
    assert ALGO_NAMES == tuple(ALGOS)
    assert EVOLVE_NAMES == ("none", *OPERATORS)


def test_an_old_sm_ppo_run_loads_evaluates_and_resumes(old_runs):
    run = str(old_runs / "sm-ppo")
    cfg = load_run_config(run)
    assert cfg.algo == "sm-ppo" and cfg.hidden_sizes == [8, 8] and cfg.population == 3
    ev = evosafe.evaluate(run, episodes=3)
    assert len(ev.returns) == 3 and ev.lengths.tolist() == [60, 60, 60]
    old_rows = read_rows(os.path.join(run, "evolution.csv"))
    assert len(old_rows) == 1 and "lambda_largest" in old_rows[0] and "lambda_max_value" not in old_rows[0]
    r = evosafe.train(resume=run, steps=256 * 8)
    assert r.resumed and r.env_steps == 256 * 8
    header = next(csv.reader(open(os.path.join(run, "evolution.csv"))))
    assert "lambda_max_value" in header and "lambda_largest" not in header  # the file keeps its own names
    rows = read_rows(os.path.join(run, "evolution.csv"))
    assert [int(x["Train/Epoch"]) for x in rows] == [3, 5, 7]
    assert rows[:1] == old_rows  # the rows before the checkpoint are kept as they were
    for x in rows[1:]:  # and the new rows fill the old columns
        assert 0 < float(x["lambda_min"]) <= float(x["lambda_median"]) <= float(x["lambda_largest"])
        assert 0 <= float(x["lambda_floored_share"]) <= 1


def test_an_old_cpo_run_keeps_its_trust_region(old_runs):
    run = str(old_runs / "cpo")
    text = open(os.path.join(run, "config.yaml")).read()
    assert "target_kl: 0.01" in text and "cpo_trust_region" not in text
    cfg = load_run_config(run)
    assert cfg.cpo_trust_region == 0.01 and cfg.target_kl == 0.01
    r = evosafe.train(resume=run, steps=256 * 4)
    assert r.env_steps == 256 * 4
    assert "cpo_trust_region: 0.01" in open(os.path.join(run, "config.yaml")).read()
    rows = read_rows(os.path.join(run, "progress.csv"))
    assert all(float(x["Train/KL"]) <= 0.01 + 1e-9 for x in rows)


def test_target_kl_is_cpo_trust_region_only_where_that_is_not_given():
    assert make_config({"algo": "cpo"}).cpo_trust_region == 0.01
    assert make_config({"algo": "cpo", "target_kl": 0.03}).cpo_trust_region == 0.03  # the old spelling
    assert make_config({"algo": "cpo", "target_kl": 0.03, "cpo_trust_region": 0.02}).cpo_trust_region == 0.02
    assert make_config({"algo": "ppo", "target_kl": 0.03}).cpo_trust_region == 0.01  # PPO's early stop only
