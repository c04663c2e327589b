# Every table published under docs/results: where the run logs behind it are, and how it is
# recomputed from them. `python tools/check_results.py` recomputes every table whose logs
# are committed and compares it with the committed file, byte for byte; it fails on a table
# that differs, on a published table (.md / .csv) that no entry names, and on an entry without
# logs that does not say why. A test runs it.
#
#   tables:  the published files, relative to docs/results
#   logs:    the folder of committed run logs (config.yaml, progress.csv[.gz], evolution.csv[.gz]),
#            or a tune study's folder (its journal, trials.csv and reference.csv are its logs)
#   plot:    the `evosafe plot` options that give the tables (algos, baseline, last_k, at_steps)
#   script:  instead of plot, an analysis script and its arguments (paths under {results}) whose
#            standard output is the one table named
#   lost:    instead of logs, for a table whose runs' logs were not kept: what is gone and where
#            its numbers can still be checked against a rerun
studies:
  turtlebot3_rerun:
    tables: [turtlebot3_rerun/results.md, turtlebot3_rerun/results.csv]
    logs: turtlebot3_rerun/runs
    plot: {algos: [ppo, sm-ppo, ppo-lag, cpo, ipo]}
  tune_sm_ppo_turtlebot3:
    tables: [tune_sm_ppo_turtlebot3/tune.md]
    logs: tune_sm_ppo_turtlebot3
    plot: {}
  omnisafe_peer_turtlebot3:
    tables: []
    logs: omnisafe_peer_turtlebot3
    checked_by: tests/test_experiments.py (the peer rows of docs/results recomputed from these progress.csv)
  safety_gymnasium:
    tables: [safety_gymnasium/report.md]
    logs: safety_gymnasium/runs
    script: [studies/analysis/safety_gymnasium_report.py, "{results}/safety_gymnasium/runs"]
  safety_gymnasium_curves:
    tables: [safety_gymnasium/results.md, safety_gymnasium/results.csv]
    logs: safety_gymnasium/runs
    plot: {baseline: ppo}
  safety_gymnasium_evolution:
    tables: [safety_gymnasium/evolution.md]
    logs: safety_gymnasium/runs
    script: [studies/analysis/evolution_report.py, "{results}/safety_gymnasium/runs", --algos, sm-ppo]
  ppo_lag_cost_normalize_halfcheetah:
    tables: [ppo_lag_cost_normalize_halfcheetah/results.md, ppo_lag_cost_normalize_halfcheetah/results.csv]
    logs: ppo_lag_cost_normalize_halfcheetah/runs
  omnisafe_own_halfcheetah:
    tables: [omnisafe_own_halfcheetah/results.md]
    logs: omnisafe_own_halfcheetah/runs
    script: [studies/analysis/omnisafe_prefix_report.py, "{results}/omnisafe_own_halfcheetah/runs",
             "{results}/safety_gymnasium/runs"]
  safety_gymnasium_resume_check:
    tables: [safety_gymnasium/retrain/resume_check.md]
    logs: safety_gymnasium/retrain/resume_check
    script: [studies/analysis/reproduction_check.py, "{results}/safety_gymnasium/runs",
             "{results}/safety_gymnasium/retrain/resume_check"]
  safety_gymnasium_retrain_reproduction:
    tables: [safety_gymnasium/retrain/reproduction.md]
    logs: safety_gymnasium/retrain/runs
    script: [studies/analysis/reproduction_check.py, "{results}/safety_gymnasium/runs",
             "{results}/safety_gymnasium/retrain/runs"]
  safety_gymnasium_retrain_evaluation:
    tables: [safety_gymnasium/retrain/evaluation.md]
    logs: safety_gymnasium/retrain/evaluation
    script: [studies/analysis/evaluate_final_policies.py, report,
             "{results}/safety_gymnasium/retrain/evaluation/evaluation.csv", "{results}/safety_gymnasium/runs"]
  safety_gymnasium_seeds_15_20_evaluation:
    tables: [safety_gymnasium/seeds_15_20/evaluation.md]
    logs: safety_gymnasium/seeds_15_20/evaluation
    script: [studies/analysis/evaluate_final_policies.py, report,
             "{results}/safety_gymnasium/seeds_15_20/evaluation/evaluation.csv",
             "{results}/safety_gymnasium/seeds_15_20/runs"]
  safety_gymnasium_five_seeds:
    tables: [safety_gymnasium/seeds_15_20/five_seeds.md]
    logs: safety_gymnasium/seeds_15_20/runs
    script: [studies/analysis/safety_gymnasium_report.py, "{results}/safety_gymnasium/runs",
             --five-seeds, "{results}/safety_gymnasium/seeds_15_20/runs"]
  safety_gymnasium_published:
    tables: [safety_gymnasium/omnisafe_published.csv]
    source: OmniSafe's benchmarks/on-policy/README.md at commit 005e482 (Table 2), copied by hand and checked
  turtlebot3:
    tables: [turtlebot3/results.md, turtlebot3/results.csv]
    lost: the study's 50 runs (table first committed in d147e2b, CPO's and IPO's rows rerun in
      8f01fb0); rerun with their logs in turtlebot3_rerun
  ablation_turtlebot3:
    tables: [ablation_turtlebot3/results.md, ablation_turtlebot3/results.csv]
    lost: the 20 runs of sm-g-abs and gaussian (table committed in d147e2b); not rerun
  sm_ppo_evaluation_turtlebot3:
    tables: [sm_ppo_evaluation_turtlebot3/results.md, sm_ppo_evaluation_turtlebot3/results.csv]
    lost: the 10 runs of sm-ppo-eval20-stochastic (table committed in d147e2b); not rerun
  doggo_goal1_long_check:
    tables: [doggo_goal1_long_check/results.md, doggo_goal1_long_check/results.csv]
    logs: doggo_goal1_long_check/runs
    plot: {at_steps: 5580000}
  doggo_goal1_long_check_evolution:
    tables: [doggo_goal1_long_check/evolution.md]
    logs: doggo_goal1_long_check/runs
    script: [studies/analysis/evolution_report.py, "{results}/doggo_goal1_long_check/runs", --at-steps, "5580000"]
  doggo_goal1:
    tables: [doggo_goal1/results.md, doggo_goal1/results.csv]
    lost: the 10 runs at 100k steps (table committed in d147e2b); not rerun
  ipo_cap_turtlebot3:
    tables: [ipo_cap_turtlebot3/results.md, ipo_cap_turtlebot3/results.csv]
    lost: the runs under the first defaults (table committed in b1088e8); not rerun
  cost_tail_turtlebot3:
    tables: [cost_tail_turtlebot3.md]
    lost: the first-defaults runs and their checkpoints (cost_tail.py evaluates the final
      policies; committed in ae1b13b); not rerun
  cpo_linearisation:
    tables: [cpo_linearisation.md]
    lost: the four CPO runs and their checkpoints (cpo_linearisation.py reloads CPO's state;
      committed in ae1b13b); not rerun
  baselines_turtlebot3_6m:
    tables: [baselines_turtlebot3_6m.md]
    lost: the 6M-step baselines study's runs (committed in ae1b13b and bb61eac); not rerun
  validate_sm_ppo_turtlebot3:
    tables: [validate_sm_ppo_turtlebot3/results.md, validate_sm_ppo_turtlebot3/results.csv]
    lost: the validation's runs (table committed in ce733d4; its experiment.yaml is committed); not rerun
  followup_ppo_lag_evolve_turtlebot3:
    tables: [followup_ppo_lag_evolve_turtlebot3/results.md, followup_ppo_lag_evolve_turtlebot3/results.csv]
    lost: the follow-up's runs (table committed in 098f6e4); not rerun
  followup_terminate_turtlebot3:
    tables: [followup_terminate_turtlebot3/results.md, followup_terminate_turtlebot3/results.csv]
    lost: the follow-up's runs (table committed in a23d189); not rerun
  update_backend_check:
    tables: [update_backend_check/results.md]
    logs: update_backend_check/runs
    script: [studies/analysis/update_backend_check.py, report, "{results}/update_backend_check/runs"]
  update_backend_learning:
    tables: [update_backend_learning/results.md]
    logs: update_backend_learning/runs
    script: [studies/analysis/update_backend_check.py, learning, "{results}/update_backend_learning/runs"]
  demo_turtlebot3:
    tables: [demo_turtlebot3/results.md, demo_turtlebot3/results.csv]
    logs: demo_turtlebot3/runs
    plot: {}
  cpo_toward_omnisafe_turtlebot3:
    tables: [cpo_toward_omnisafe_turtlebot3/round1.md, cpo_toward_omnisafe_turtlebot3/round2_round3.md,
             cpo_toward_omnisafe_turtlebot3/ipo_toward_omnisafe.md, cpo_toward_omnisafe_turtlebot3/ten_seeds.md]
    lost: our variant runs (tables committed from da21f13 to 1b83908 and in 9457e67); the OmniSafe peer's rows in these tables are recomputed
      from omnisafe_peer_turtlebot3
  convergence_turtlebot3:
    tables: [convergence_turtlebot3/results.md, convergence_turtlebot3/results.csv]
    logs: convergence_turtlebot3/runs
    plot: {}
  convergence_slopes_turtlebot3:
    tables: [convergence_turtlebot3/slopes.md]
    logs: convergence_turtlebot3/runs
    script: [studies/analysis/convergence_report.py, "6M={results}/convergence_turtlebot3/runs",
             "2M (the study's rerun)={results}/turtlebot3_rerun/runs"]
  cost_critic_layout:
    tables: [cost_critic_layout/results.md, cost_critic_layout/results.csv, cost_critic_layout/constraints.md,
             cost_critic_layout/constraints.csv]
    logs: cost_critic_layout/runs
    plot: {baseline: separate}
  constraints_turtlebot3:
    tables: [constraints_turtlebot3/results.md, constraints_turtlebot3/results.csv,
             constraints_turtlebot3/constraints.md, constraints_turtlebot3/constraints.csv]
    logs: constraints_turtlebot3/runs
    plot: {baseline: ppo}
  constraints_turtlebot3_vs_sum:
    tables: [constraints_turtlebot3/vs_sum/results.md, constraints_turtlebot3/vs_sum/results.csv]
    logs: constraints_turtlebot3/runs
    plot: {baseline: ppo-lag-sum}
  constraints_pointbutton1:
    tables: [constraints_pointbutton1/results.md, constraints_pointbutton1/results.csv,
             constraints_pointbutton1/constraints.md, constraints_pointbutton1/constraints.csv]
    logs: constraints_pointbutton1/runs
    plot: {baseline: ppo-lag-sum}
  update_backend_quality:
    tables: [update_backend_quality/results.md, update_backend_quality/results.csv]
    logs: update_backend_quality/runs
    plot: {baseline: ppo-lag-torch}
  update_backend_quality_first_epochs:
    tables: [update_backend_quality/first_epochs/results.md, update_backend_quality/first_epochs/results.csv]
    logs: update_backend_quality/runs
    plot: {baseline: ppo-lag-torch, at_steps: 20000}
