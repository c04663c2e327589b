"""The training configuration: one typed dataclass, one name per hyperparameter.

A field's name is its key in ``config.yaml``, its flag on the command line (``steps_per_epoch`` ->
``--steps-per-epoch``) and, where it is logged, its name in the logs. Defaults follow OmniSafe's
on-policy configs (``configs/on-policy/PPO.yaml``); the few values that depend on the task are in
:data:`ENV_PRESETS`, applied only where the user did not set the field, and recorded in the
resolved ``config.yaml`` of every run.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field

import numpy as np
import yaml

from .errors import EvosafeError


def _f(default, help, **kw):
    if isinstance(default, (list, dict, tuple)):
        value = default
        return field(default_factory=lambda: type(value)(value), metadata={"help": help, **kw})
    return field(default=default, metadata={"help": help, **kw})


@dataclass
class TrainConfig:
    # -- what to run ------------------------------------------------------------------------
    algo: str = _f("ppo", "algorithm: ppo, sm-ppo (PPO + safety-informed evolution), ppo-lag, cpo, ipo")
    env: str = _f("TurtleBot3Nav-v0", "environment id: TurtleBot3Nav-v0 or any Safety-Gymnasium id")
    seed: int = _f(0, "random seed of the run (network init, sampling, environments)")
    steps: int = _f(1_000_000, "total environment steps of training")
    num_envs: int = _f(1, "parallel sub-environments")
    env_options: dict = _f({}, "options passed to make_env, e.g. {n_beams: 24}")
    # -- rollout and update -----------------------------------------------------------------
    steps_per_epoch: int = _f(2048, "environment steps per epoch, over all sub-environments")
    update_iters: int = _f(40, "passes over the epoch's data per update")
    batch_size: int = _f(64, "minibatch size")
    gamma: float = _f(0.99, "reward discount")
    cost_gamma: float = _f(0.99, "cost discount")
    lam: float = _f(0.95, "GAE lambda for the reward advantage")
    lam_c: float = _f(0.95, "GAE lambda for the cost advantage")
    clip: float = _f(0.2, "PPO clip ratio")
    target_kl: float = _f(0.02, "PPO family: stop the update passes when the mean KL to the rollout policy exceeds "
                          "this; cpo: the trust-region size")
    kl_early_stop: bool = _f(True, "stop the update passes early at target_kl")
    entropy_coef: float = _f(0.0, "entropy bonus coefficient")
    actor_lr: float = _f(3e-4, "policy learning rate (Adam, eps 1e-5)")
    critic_lr: float = _f(3e-4, "reward and cost critic learning rate")
    linear_lr_decay: bool = _f(True, "decay both learning rates linearly to 0 over training")
    max_grad_norm: float = _f(40.0, "gradient-norm clip (0: off)")
    critic_norm_coef: float = _f(0.001, "L2 penalty on critic weights")
    adv_norm: bool = _f(True, "standardise advantages per minibatch")
    obs_normalize: bool = _f(True, "running observation normalisation (part of the agent)")
    obs_clip: float = _f(10.0, "clip normalised observations to +-obs_clip")
    reward_normalize: bool = _f(False, "scale rewards by the running std of the discounted return")
    cost_normalize: bool = _f(False, "scale costs by the running std of the discounted cost")
    # -- networks ---------------------------------------------------------------------------
    hidden_sizes: list = _f([64, 64], "hidden layer sizes of the policy and of both critics")
    activation: str = _f("tanh", "hidden activation: tanh or relu")
    init_std: float = _f(0.5, "initial std of the Gaussian policy (state-independent log-std)")
    # -- constraint (used by the constrained algorithms; PPO only reports it) -----------------
    cost_limit: float = _f(25.0, "episodic cost limit d")
    lagrangian_init: float = _f(0.001, "ppo-lag: initial Lagrange multiplier")
    lambda_lr: float = _f(0.035, "ppo-lag: learning rate of the multiplier (Adam)")
    lagrangian_method: str = _f("gradient", "ppo-lag: multiplier update, gradient or pid (Stooke et al. 2020)")
    pid_kp: float = _f(0.1, "ppo-lag pid: proportional gain")
    pid_ki: float = _f(0.01, "ppo-lag pid: integral gain")
    pid_kd: float = _f(0.01, "ppo-lag pid: derivative gain")
    pid_d_delay: int = _f(10, "ppo-lag pid: epochs between the costs the derivative compares")
    pid_ema: float = _f(0.95, "ppo-lag pid: smoothing of the proportional and derivative signals")
    ipo_kappa: float = _f(0.01, "ipo: barrier coefficient kappa = 1/t")
    ipo_penalty_max: float = _f(1.0, "ipo: cap of the penalty kappa / (d - J_C)")
    cg_iters: int = _f(15, "cpo: conjugate-gradient iterations")
    cg_damping: float = _f(0.1, "cpo: damping added to the Fisher-vector product")
    fvp_fraction: float = _f(0.2, "cpo: share of the epoch's states the Fisher-vector products average over "
                             "(every k-th state, as OpenAI Baselines' TRPO; 1: all)")
    line_search_steps: int = _f(20, "cpo: backtracking line-search steps")
    line_search_decay: float = _f(0.8, "cpo: step shrink factor of the line search")
    # -- the evolutionary step (SM-PPO; any algorithm with --evolve) ------------------------
    evolve: str = _f("none", "mutation operator of the evolutionary step: none, safety (SM-PPO), safe-abs (SM-G-ABS), "
                     "gaussian; --algo sm-ppo means ppo with safety")
    population: int = _f(10, "mutated individuals per generation (the agent's copy is evaluated beside them)")
    mut_std: float = _f(0.0002, "std of the Gaussian draw G per weight (safety: delta = G / lambda)")
    lambda_max: float = _f(0.01, "sensitivities <= lambda_max are replaced by lambda_max (caps 1/lambda)")
    sens_batch: int = _f(256, "states per sensitivity batch (sampled from the cost buffer)")
    eval_episodes: int = _f(5, "evaluation episodes per individual")
    evo_every: int = _f(10, "epochs between generations")
    cost_buffer_size: int = _f(100_000, "capacity of the cost buffer B_C (FIFO)")
    transfer_tau: float = _f(1.0, "transfer theta_a <- tau theta_best + (1 - tau) theta_a (1: copy)")
    eval_stochastic: bool = _f(False, "evaluate individuals with sampled actions instead of the mean")
    eval_to_cost_buffer: bool = _f(False, "also store in B_C the unsafe states the population visits while it is "
                                   "evaluated (not only the rollouts')")
    count_eval_steps: bool = _f(False, "count evaluation steps towards the steps budget")
    # -- bookkeeping ------------------------------------------------------------------------
    run_dir: str = _f("", "run directory (default runs/<algo>-<env>/seed-<seed>)")
    checkpoint_every: int = _f(10, "epochs between checkpoints (one is always written at the end)")
    log_window: int = _f(100, "Metrics/* are means over the last log_window finished episodes")
    tensorboard: bool = _f(True, "write TensorBoard events")
    torch_threads: int = _f(1, "torch CPU threads (small networks run fastest on one)")

    def validate(self) -> "TrainConfig":
        positive = ["steps", "num_envs", "steps_per_epoch", "update_iters", "batch_size", "actor_lr",
                    "critic_lr", "checkpoint_every", "log_window", "torch_threads", "init_std", "obs_clip"]
        for name in positive:
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v) and v > 0):
                raise EvosafeError(f"{name} must be a positive number, got {v!r}")
        for name in ["gamma", "cost_gamma", "lam", "lam_c"]:
            v = getattr(self, name)
            if not 0.0 <= v <= 1.0:
                raise EvosafeError(f"{name} must lie in [0, 1], got {v!r}")
        for name in ["clip", "target_kl", "entropy_coef", "max_grad_norm", "critic_norm_coef"]:
            if not getattr(self, name) >= 0:
                raise EvosafeError(f"{name} must be >= 0, got {getattr(self, name)!r}")
        if self.steps_per_epoch % self.num_envs:
            raise EvosafeError(
                f"steps_per_epoch ({self.steps_per_epoch}) must be a multiple of num_envs ({self.num_envs})"
            )
        if self.batch_size > self.steps_per_epoch:
            raise EvosafeError(f"batch_size ({self.batch_size}) exceeds steps_per_epoch ({self.steps_per_epoch})")
        if not self.hidden_sizes or any(not isinstance(h, int) or h < 1 for h in self.hidden_sizes):
            raise EvosafeError(f"hidden_sizes must be a non-empty list of positive ints, got {self.hidden_sizes!r}")
        if self.activation not in ("tanh", "relu"):
            raise EvosafeError(f"activation must be tanh or relu, got {self.activation!r}")
        from .algos import ALGOS
        from .evolution.mutations import OPERATORS

        if self.algo not in ALGOS:
            raise EvosafeError(f"unknown algorithm {self.algo!r}; choose one of {', '.join(ALGOS)}")
        if self.lagrangian_method not in ("gradient", "pid"):
            raise EvosafeError(f"lagrangian_method must be gradient or pid, got {self.lagrangian_method!r}")
        for name in ["cg_iters", "line_search_steps", "pid_d_delay"]:
            if not isinstance(getattr(self, name), int) or getattr(self, name) < 1:
                raise EvosafeError(f"{name} must be an integer >= 1, got {getattr(self, name)!r}")
        if not 0 < self.fvp_fraction <= 1:
            raise EvosafeError(f"fvp_fraction must lie in (0, 1], got {self.fvp_fraction!r}")
        if not 0 < self.line_search_decay < 1:
            raise EvosafeError(f"line_search_decay must lie in (0, 1), got {self.line_search_decay!r}")
        for name in ["lagrangian_init", "lambda_lr", "ipo_kappa", "ipo_penalty_max", "cg_damping", "cost_limit"]:
            if not getattr(self, name) >= 0:
                raise EvosafeError(f"{name} must be >= 0, got {getattr(self, name)!r}")

        if self.evolve not in ("none", *OPERATORS):
            raise EvosafeError(f"evolve must be one of none, {', '.join(OPERATORS)}; got {self.evolve!r}")
        if self.algo == "sm-ppo" and self.evolve != "safety":
            raise EvosafeError(f"sm-ppo is PPO with --evolve safety; for --evolve {self.evolve} use --algo ppo")
        for name in ["population", "sens_batch", "eval_episodes", "evo_every", "cost_buffer_size"]:
            v = getattr(self, name)
            if not isinstance(v, int) or v < 1:
                raise EvosafeError(f"{name} must be an integer >= 1, got {v!r}")
        if not self.mut_std >= 0:
            raise EvosafeError(f"mut_std must be >= 0, got {self.mut_std!r}")
        if not self.lambda_max > 0:
            raise EvosafeError(f"lambda_max must be > 0, got {self.lambda_max!r}")
        if not 0 < self.transfer_tau <= 1:
            raise EvosafeError(f"transfer_tau must lie in (0, 1], got {self.transfer_tau!r}")
        if self.cost_buffer_size < self.sens_batch:
            raise EvosafeError(f"cost_buffer_size ({self.cost_buffer_size}) must hold at least sens_batch ({self.sens_batch})")
        if not isinstance(self.env_options, dict):
            raise EvosafeError(f"env_options must be a mapping, got {self.env_options!r}")
        return self

    @property
    def rollout_length(self) -> int:
        return self.steps_per_epoch // self.num_envs

    def to_dict(self) -> dict:
        return dataclasses.asdict(self)


# Task-dependent defaults. OmniSafe's 2048 steps x 40 passes x minibatch 64 suits one MuJoCo env;
# the batched TurtleBot3 simulator wants many envs and large minibatches to be fast.
ENV_PRESETS = {
    "TurtleBot3Nav-v0": {"num_envs": 32, "steps_per_epoch": 8192, "batch_size": 1024, "update_iters": 10},
}

# Algorithm-dependent defaults (OmniSafe's CPO.yaml uses a 0.01 trust region).
ALGO_PRESETS = {"cpo": {"target_kl": 0.01}}

FIELDS = {f.name: f for f in dataclasses.fields(TrainConfig)}
_DEFAULTS = TrainConfig()


def coerce_like(name: str, value, default, where: str = ""):
    """``value`` checked against the type of ``default`` (the field's declaration): bools are
    true/false, ints integers, floats finite numbers, lists and mappings of their kind; the one
    place every option from YAML, the command line or the Python API is type-checked."""
    label = f"{where}option {name}" if where else name
    if isinstance(default, bool):
        if isinstance(value, str) and value.lower() in ("true", "false", "1", "0", "yes", "no"):
            return value.lower() in ("true", "1", "yes")
        if not isinstance(value, (bool, np.bool_)):
            raise EvosafeError(f"{label} must be true or false, got {value!r}")
        return bool(value)
    if isinstance(default, int):
        if isinstance(value, float) and value.is_integer():
            value = int(value)
        if isinstance(value, np.integer):
            value = int(value)
        if not isinstance(value, int) or isinstance(value, bool):
            raise EvosafeError(f"{label} must be an integer, got {value!r}")
        return value
    if isinstance(default, float):
        if isinstance(value, (bool, np.bool_)) or not isinstance(value, (int, float, np.integer, np.floating)):
            raise EvosafeError(f"{label} must be a number, got {value!r}")
        if not math.isfinite(value):
            raise EvosafeError(f"{label} must be a finite number, got {value!r}")
        return float(value)
    if isinstance(default, (list, tuple)):
        if isinstance(value, int) and not isinstance(value, bool):
            value = [value]
        if not isinstance(value, (list, tuple)):
            raise EvosafeError(f"{label} must be a list, got {value!r}")
        return type(default)(value)
    if isinstance(default, dict):
        if value is None:
            return {}
        if not isinstance(value, dict):
            raise EvosafeError(f"{label} must be a mapping, got {value!r}")
        return dict(value)
    if isinstance(default, str) and not isinstance(value, str):
        raise EvosafeError(f"{label} must be a string, got {value!r}")
    return value


def _coerce(name: str, value):
    """Check a value from YAML, the command line or the API against the field's type."""
    return coerce_like(name, value, getattr(_DEFAULTS, name))


def make_config(overrides: dict, extra_fields: dict | None = None) -> TrainConfig:
    """Defaults <- env preset (for fields not given) <- ``overrides``; validated."""
    fields = dict(FIELDS)
    for key in overrides:
        if key not in fields:
            close = [k for k in fields if k.split("_")[0] == key.split("_")[0]]
            hint = f" (did you mean {', '.join(close)}?)" if close else ""
            raise EvosafeError(f"unknown config key {key!r}{hint}")
    values = {k: _coerce(k, v) for k, v in overrides.items()}
    if values.get("algo") == "sm-ppo":
        values.setdefault("evolve", "safety")
    env = values.get("env", TrainConfig.env)
    for k, v in ENV_PRESETS.get(env, {}).items():
        values.setdefault(k, v)
    for k, v in ALGO_PRESETS.get(values.get("algo", TrainConfig.algo), {}).items():
        values.setdefault(k, v)
    return TrainConfig(**values).validate()


def load_yaml(path: str) -> dict:
    try:
        with open(path, encoding="utf-8") as fh:
            data = yaml.safe_load(fh) or {}
    except OSError as e:
        raise EvosafeError(f"cannot read config file {path}: {e.strerror}") from None
    except (UnicodeDecodeError, ValueError) as e:
        raise EvosafeError(f"config file {path} is not a text file ({type(e).__name__})") from None
    except yaml.YAMLError as e:
        raise EvosafeError(f"config file {path} is not valid YAML: {str(e).splitlines()[0]}") from None
    if not isinstance(data, dict):
        raise EvosafeError(f"config file {path} must hold a mapping of keys to values")
    return data


def dump_yaml(cfg: TrainConfig) -> str:
    return yaml.safe_dump(cfg.to_dict(), sort_keys=False)
