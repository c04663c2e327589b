site_name: evosafe
site_description: Safe deep reinforcement learning with evolution (SM-PPO and its baselines)
docs_dir: docs
site_dir: site
theme:
  name: material
  features: [navigation.sections, navigation.top, content.code.copy]
markdown_extensions:
  - admonition
  - tables
  - toc:
      permalink: true
  - pymdownx.superfences
extra_css: [css/extra.css]
hooks:
  - mkdocs_hooks.py
plugins:
  - search
  - mkdocstrings:
      handlers:
        python:
          paths: [src]
          options:
            docstring_style: null
            show_source: false
            show_root_heading: true
            show_root_full_path: false
            heading_level: 2
            members_order: source
            show_signature_annotations: true
            separate_signature: true
            line_length: 88
nav:
  - Home: index.md
  - Getting started: getting-started.md
  - Your own task: your-own-task.md
  - The tasks: tasks.md
  - SM-PPO: sm-ppo.md
  - The baselines: baselines.md
  - Several constraints: constraints.md
  - Studies and tuning: studies.md
  - The Doggo study on a cluster: cluster.md
  - Results:
      - Overview: results/README.md
      - The TurtleBot3 study:
          - Ten seeds (rerun): results/turtlebot3_rerun/results.md
          - Ten seeds (first run): results/turtlebot3/results.md
          - The demo: results/demo_turtlebot3/results.md
          - Baselines at 6M steps: results/baselines_turtlebot3_6m.md
          - Three times the budget, protocol: results/convergence_turtlebot3/protocol.md
          - Three times the budget, results: results/convergence_turtlebot3/results.md
          - Three times the budget, slopes: results/convergence_turtlebot3/slopes.md
          - Mutation ablation: results/ablation_turtlebot3/results.md
          - SM-PPO's search: results/tune_sm_ppo_turtlebot3/tune.md
          - The search's validation: results/validate_sm_ppo_turtlebot3/results.md
          - SM-PPO's evaluation episodes: results/sm_ppo_evaluation_turtlebot3/results.md
          - Evolution for Lagrangian PPO: results/followup_ppo_lag_evolve_turtlebot3/results.md
          - Ending at the first collision: results/followup_terminate_turtlebot3/results.md
          - Cost tail: results/cost_tail_turtlebot3.md
      - CPO and IPO against OmniSafe:
          - Round 1: results/cpo_toward_omnisafe_turtlebot3/round1.md
          - Rounds 2 and 3: results/cpo_toward_omnisafe_turtlebot3/round2_round3.md
          - Ten seeds: results/cpo_toward_omnisafe_turtlebot3/ten_seeds.md
          - IPO toward OmniSafe: results/cpo_toward_omnisafe_turtlebot3/ipo_toward_omnisafe.md
          - IPO's penalty cap: results/ipo_cap_turtlebot3/results.md
          - CPO's linearisation: results/cpo_linearisation.md
      - Safety-Gymnasium:
          - Protocol: results/safety_gymnasium/protocol.md
          - Report: results/safety_gymnasium/report.md
          - Results: results/safety_gymnasium/results.md
          - The evolutionary step: results/safety_gymnasium/evolution.md
          - Retraining: results/safety_gymnasium/retrain/README.md
          - Resume check: results/safety_gymnasium/retrain/resume_check.md
          - Reproduction check: results/safety_gymnasium/retrain/reproduction.md
          - Evaluated as OmniSafe evaluates: results/safety_gymnasium/retrain/evaluation.md
          - Seeds 15 and 20: results/safety_gymnasium/seeds_15_20/README.md
          - Seeds 15 and 20 evaluated: results/safety_gymnasium/seeds_15_20/evaluation.md
          - Five seeds on HalfCheetahVelocity: results/safety_gymnasium/seeds_15_20/five_seeds.md
          - OmniSafe's own runs: results/omnisafe_own_halfcheetah/results.md
          - Lagrangian PPO with cost normalisation: results/ppo_lag_cost_normalize_halfcheetah/results.md
      - DoggoGoal1:
          - Small study: results/doggo_goal1/results.md
          - Long check: results/doggo_goal1_long_check/results.md
          - Long check, evolution: results/doggo_goal1_long_check/evolution.md
      - Several constraints:
          - Two constraints on TurtleBot3: results/constraints_turtlebot3/README.md
          - Two constraints on TurtleBot3, protocol: results/constraints_turtlebot3/protocol.md
          - Two constraints on TurtleBot3, results: results/constraints_turtlebot3/results.md
          - Two constraints on TurtleBot3, constraints: results/constraints_turtlebot3/constraints.md
          - Two constraints on TurtleBot3, against the summed cost: results/constraints_turtlebot3/vs_sum/results.md
          - Three constraints on PointButton1: results/constraints_pointbutton1/README.md
          - Three constraints on PointButton1, protocol: results/constraints_pointbutton1/protocol.md
          - Three constraints on PointButton1, results: results/constraints_pointbutton1/results.md
          - Three constraints on PointButton1, constraints: results/constraints_pointbutton1/constraints.md
          - Cost critic layout: results/cost_critic_layout/README.md
          - Cost critic layout, protocol: results/cost_critic_layout/protocol.md
          - Cost critic layout, results: results/cost_critic_layout/results.md
          - Cost critic layout, constraints: results/cost_critic_layout/constraints.md
      - Speed:
          - The compiled update's training: results/update_backend_quality/README.md
          - The compiled update's training, protocol: results/update_backend_quality/protocol.md
          - The compiled update's training, last epochs: results/update_backend_quality/results.md
          - The compiled update's training, first epochs: results/update_backend_quality/first_epochs/results.md
          - The compiled update against float64: results/update_backend_check/README.md
          - The compiled update against float64, protocol: results/update_backend_check/protocol.md
          - The compiled update against float64, tables: results/update_backend_check/results.md
          - The compiled update's learning over ten seeds: results/update_backend_learning/README.md
          - The compiled update's learning over ten seeds, protocol: results/update_backend_learning/protocol.md
          - The compiled update's learning over ten seeds, tables: results/update_backend_learning/results.md
  - Reliability: reliability.md
  - Benchmarks: benchmarks.md
  - Design: design.md
  - Glossary: glossary.md
  - Reference:
      - Python API: api.md
      - Training options: options.md
