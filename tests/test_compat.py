"""Run directories written before the configuration was sectioned still load, evaluate
and resume. ``tests/data/runs-44d3b4a`` holds two tiny runs trained by evosafe at commit 44d3b4a:
an SM-PPO run (its ``evolution.csv`` has the old column names) and a CPO run (its
``config.yaml`` gives the trust region as ``target_kl``)."""

import csv
import os
import shutil

import pytest

import evosafe
from evosafe.algos import ALGOS
from evosafe import checkpoint as ckpt
from evosafe.checkpoint import checkpoint_path
from evosafe.config import ALGO_NAMES, EVOLVE_NAMES, make_config, saved_config
from evosafe.evaluation import load_agent
from evosafe.evolution import OPERATORS
from evosafe.logging import read_rows
from evosafe.rundir import load_run_config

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
    # trained before cpo_constraint existed, i.e. per-step, which is no longer the default
    assert "cpo_constraint" not in text and cfg.cpo_constraint == "per-step"
    assert "constraint_estimate" not in text and cfg.constraint_estimate == "rollout"
    assert make_config({"algo": "cpo"}).cpo_constraint == "episodic"
    r = evosafe.train(resume=run, steps=256 * 4)
    assert r.env_steps == 256 * 4
    assert "cpo_trust_region: 0.01" in open(os.path.join(run, "config.yaml")).read()
    assert "cpo_constraint: per-step" in open(os.path.join(run, "config.yaml")).read()
    state = ckpt.load(checkpoint_path(run))  # the checkpoint's copy of the config says the same
    assert state["config"]["cpo_constraint"] == "per-step" and load_agent(run)[1].cpo_constraint == "per-step"
    rows = read_rows(os.path.join(run, "progress.csv"))
    assert all(float(x["Train/KL"]) <= 0.01 + 1e-9 for x in rows)


def test_target_kl_is_cpo_trust_region_only_where_that_is_not_given():
    assert make_config({"algo": "cpo"}).cpo_trust_region == 0.01
    assert make_config({"algo": "cpo", "target_kl": 0.03}).cpo_trust_region == 0.03  # the old spelling
    assert make_config({"algo": "cpo", "target_kl": 0.03, "cpo_trust_region": 0.02}).cpo_trust_region == 0.02
    assert make_config({"algo": "ppo", "target_kl": 0.03}).cpo_trust_region == 0.01  # PPO's early stop only


def test_cpo_has_its_own_critic_settings_over_the_task_preset():
    cpo, ppo = make_config({"algo": "cpo"}), make_config({"algo": "ppo"})
    assert (cpo.batch_size, cpo.critic_lr) == (128, 0.001) and (ppo.batch_size, ppo.critic_lr) == (1024, 0.0003)
    assert make_config({"algo": "cpo", "env": "SafetyPointGoal1-v0"}).batch_size == 128
    assert make_config({"algo": "cpo", "batch_size": 256, "critic_lr": 0.002}).batch_size == 256  # the user's wins
    assert make_config({"algo": "cpo", "critic_lr": 0.002}).critic_lr == 0.002
    # a saved configuration keeps what it says, and what it does not say means the default of its time
    saved = make_config({"algo": "cpo", "cpo_constraint": "per-step"}).to_dict()
    assert saved_config(saved).to_dict() == saved
    del saved["cpo_constraint"]
    assert saved_config(saved).cpo_constraint == "per-step" and make_config(saved).cpo_constraint == "episodic"


def test_ipo_takes_the_window_and_the_epoch_scope_but_a_saved_run_keeps_its_own():
    ipo, lag = make_config({"algo": "ipo"}), make_config({"algo": "ppo-lag"})
    assert (ipo.constraint_estimate, ipo.adv_norm_scope) == ("window", "epoch")
    assert (lag.constraint_estimate, lag.adv_norm_scope) == ("rollout", "minibatch")  # only IPO's changed
    assert make_config({"algo": "ipo", "constraint_estimate": "rollout"}).constraint_estimate == "rollout"
    assert make_config({"algo": "ipo", "adv_norm_scope": "minibatch"}).constraint_estimate == "window"
    # an IPO run saved before the two options existed was trained with the rollout's J_C, per minibatch
    saved = make_config({"algo": "ipo"}).to_dict()
    assert saved_config(saved).to_dict() == saved
    del saved["constraint_estimate"], saved["adv_norm_scope"]
    old = saved_config(saved)
    assert (old.constraint_estimate, old.adv_norm_scope) == ("rollout", "minibatch")
    assert make_config(saved).constraint_estimate == "window"
