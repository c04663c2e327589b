"""The training configuration: one typed record in sections, one name per hyperparameter.

The options are declared in sections (:data:`SECTIONS`: run, environment, PPO, networks,
constraint, CPO, IPO, evolution), each field with its default, help line and limits
(:func:`option`); :class:`TrainConfig` is all sections as one flat record. A field's name is its key in ``config.yaml``, its flag on the command line (``steps_per_epoch`` ->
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

from .compat import legacy_aliases, with_saved_run_defaults
from .errors import EvosafeError
from .names import check_env_id


def option(default, help, *, above=None, at_least=None, at_most=None, below=None, choices=None, noun=None,
           per_constraint=False):
    """One option: its default, its help line and its limits, kept beside the field (metadata).

    ``above``/``at_least`` and ``below``/``at_most`` bound numbers (strictly / inclusively);
    ``choices`` lists the allowed strings (``noun`` names one in the error: "unknown algorithm").
    ``per_constraint``: a number that may also be given once per constraint (a list, in the order
    of the task's costs; one number applies to every constraint), read by
    :meth:`TrainConfig.per_constraint`.
    :meth:`TrainConfig.validate` checks every field against
    its own limits; only the rules that tie two fields together are written there.
    """
    meta = {"help": help, "above": above, "at_least": at_least, "at_most": at_most, "below": below,
            "choices": choices, "noun": noun, "per_constraint": per_constraint}
    if isinstance(default, (list, dict, tuple)):
        value = default
        return field(default_factory=lambda: type(value)(value), metadata=meta)
    return field(default=default, metadata=meta)


def limit_text(meta: dict) -> str:
    """The limits of a field in words (``"> 0"``, ``"in [0, 1]"``, ``"one of tanh, relu"``), or ''."""
    if meta.get("choices"):
        return "one of " + ", ".join(meta["choices"])
    lo = ("(", meta["above"]) if meta.get("above") is not None else ("[", meta.get("at_least"))
    hi = (")", meta["below"]) if meta.get("below") is not None else ("]", meta.get("at_most"))
    if lo[1] is not None and hi[1] is not None:
        return f"in {lo[0]}{lo[1]}, {hi[1]}{hi[0]}"
    if lo[1] is not None:
        return f"{'>' if lo[0] == '(' else '>='} {lo[1]}"
    if hi[1] is not None:
        return f"{'<' if hi[0] == ')' else '<='} {hi[1]}"
    return ""


def within(value, meta: dict) -> bool:
    """Whether ``value`` (already of the field's type) lies within the field's limits."""
    if meta.get("choices"):
        return value in meta["choices"]
    if meta.get("per_constraint") and isinstance(value, list):
        return all(within(v, {**meta, "per_constraint": False}) for v in value)
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        return True
    checks = [(meta.get("above"), lambda b: value > b), (meta.get("at_least"), lambda b: value >= b),
              (meta.get("at_most"), lambda b: value <= b), (meta.get("below"), lambda b: value < b)]
    return all(bound is None or ok(bound) for bound, ok in checks)


# The algorithms and mutation operators by their command-line names (the registries in
# ``algos/__init__.py`` and ``evolution/mutations.py`` hold the same names; a test checks it).
ALGO_NAMES = ("ppo", "sm-ppo", "ppo-lag", "cpo", "ipo")
MAX_SEED = 2**31 - 1  # every generator a run seeds (NumPy's, torch's, the tasks' streams) takes it


def is_seed(x) -> bool:
    """Whether ``x`` is a seed every generator takes: an integer (NumPy's too, not a bool) in
    [0, :data:`MAX_SEED`]."""
    import numpy as np

    return isinstance(x, (int, np.integer)) and not isinstance(x, (bool, np.bool_)) and 0 <= x <= MAX_SEED
EVOLVE_NAMES = ("none", "safety", "safe-abs", "gaussian")


# -- the sections of the configuration ------------------------------------------------------
# Each section is a dataclass of its own; TrainConfig is all of them as one flat record, so a
# field's name is still its config.yaml key and its flag. ``cfg.section(EvolutionOptions)``
# gives one section's values to the code that needs only those (the evolutionary step).

@dataclass
class RunOptions:
    """What to run and how it is recorded."""
    algo: str = option("ppo", "algorithm: ppo, sm-ppo (PPO + safety-informed evolution), ppo-lag, cpo, ipo",
                       choices=ALGO_NAMES, noun="algorithm")
    seed: int = option(0, "random seed of the run (network init, sampling, environments)", at_least=0,
                       at_most=MAX_SEED)
    steps: int = option(1_000_000, "total environment steps of training", above=0)
    run_dir: str = option("", "run directory (default runs/<algo>/<env>/seed-<seed>, a sweep's layout)")
    checkpoint_every: int = option(10, "epochs between checkpoints (one is always written at the end)", above=0)
    log_window: int = option(100, "Metrics/* are means over the last log_window finished episodes", above=0)
    tensorboard: bool = option(True, "write TensorBoard events")
    torch_threads: int = option(1, "CPU threads of torch and of the BLAS that NumPy and numba call (small networks "
                                   "run fastest on one)", above=0)


@dataclass
class EnvironmentOptions:
    """The task, its batch of sub-environments and how its signals are normalised."""
    env: str = option("TurtleBot3Nav-v0", "environment id: TurtleBot3Nav-v0, any Safety-Gymnasium or Gymnasium id, "
                      "or package.module:factory")
    num_envs: int = option(1, "parallel sub-environments (a batch of 1024 already fills a core)", above=0,
                           at_most=65_536)
    env_options: dict = option({}, "options passed to make_env, e.g. {n_beams: 24}")
    obs_normalize: bool = option(True, "running observation normalisation (part of the agent)")
    obs_clip: float = option(10.0, "clip normalised observations to +-obs_clip", above=0)
    reward_normalize: bool = option(False, "scale rewards by the running std of the discounted return")
    cost_normalize: bool = option(False, "scale costs by the running std of the discounted cost")


@dataclass
class PPOOptions:
    """Rollout, advantages and the clipped policy update (every algorithm's critics use it too)."""
    steps_per_epoch: int = option(2048, "environment steps per epoch, over all sub-environments", above=0)
    update_iters: int = option(40, "passes over the epoch's data per update", above=0)
    batch_size: int = option(64, "minibatch size", above=0)
    gamma: float = option(0.99, "reward discount", at_least=0, at_most=1)
    cost_gamma: float = option(0.99, "cost discount", at_least=0, at_most=1)
    lam: float = option(0.95, "GAE lambda for the reward advantage", at_least=0, at_most=1)
    lam_c: float = option(0.95, "GAE lambda for the cost advantage", at_least=0, at_most=1)
    clip: float = option(0.2, "PPO clip ratio", at_least=0)
    target_kl: float = option(0.02, "PPO family: stop the update passes when the mean KL to the rollout policy "
                              "exceeds this (for cpo, an old name of cpo_trust_region)", at_least=0)
    kl_early_stop: bool = option(True, "stop the update passes early at target_kl")
    entropy_coef: float = option(0.0, "entropy bonus coefficient", at_least=0)
    actor_lr: float = option(3e-4, "policy learning rate (Adam, eps 1e-5)", above=0)
    critic_lr: float = option(3e-4, "reward and cost critic learning rate", above=0)
    linear_lr_decay: bool = option(True, "decay both learning rates linearly to 0 over training")
    critic_lr_decay: bool = option(True, "with linear_lr_decay, decay the critics' learning rate too (false: only the "
                                   "policy's, as OmniSafe 0.5.0, whose critics keep theirs)")
    max_grad_norm: float = option(40.0, "gradient-norm clip (0: off)", at_least=0)
    critic_norm_coef: float = option(0.001, "L2 penalty on critic weights", at_least=0)
    adv_norm: bool = option(True, "standardise the advantages (see adv_norm_scope)")
    adv_norm_scope: str = option("minibatch", "PPO family: standardise A_R and A_C in each minibatch (minibatch), or "
                                 "standardise A_R and only centre A_C over the whole epoch (epoch: OmniSafe 0.5.0's "
                                 "buffer); CPO always does the latter", choices=("minibatch", "epoch"))
    update_backend: str = option("auto", "the minibatch steps with torch autograd (torch), compiled with numba (numba: "
                                 "each pass over the epoch in one call; algos/ppo_numba.py; for cpo its critics' "
                                 "passes, its trust-region step stays torch's; with one env the rollout's policy step too, "
                                 "agent.compiled_actor_step), or written out in NumPy (numpy: "
                                 "algos/ppo_numpy.py; not cpo); the three compute the same update, equal up to "
                                 "float32 rounding. auto (the default): numba where it applies (one cost), torch elsewhere; a run's "
                                 "config.yaml records the one that ran",
                                 choices=("auto", "torch", "numba", "numpy"))


@dataclass
class NetworkOptions:
    """The policy and the critics."""
    hidden_sizes: list = option([64, 64], "hidden layer sizes of the policy and of the critics")
    activation: str = option("tanh", "hidden activation: tanh or relu", choices=("tanh", "relu"))
    init_std: float = option(0.5, "initial std of the Gaussian policy (state-independent log-std)", above=0)
    cost_critic: str = option("shared", "several constraints: one cost critic with a head per constraint (shared: the "
                              "cost of one critic whatever their number) or a cost critic per constraint (separate); "
                              "one constraint: the same network either way", choices=("shared", "separate"))


@dataclass
class ConstraintOptions:
    """The cost limit and Lagrangian PPO's multiplier (PPO only reports the cost)."""
    cost_limit: float = option(25.0, "episodic cost limit d; several constraints: one limit per cost, in the order "
                               "of the task's costs (one value: the same limit for all)", at_least=0,
                               per_constraint=True)
    combine_costs: bool = option(False, "several constraints: train on their sum under one cost_limit (what a "
                                 "library with one cost does), still logging each constraint's cost")
    constraint_estimate: str = option("rollout", "the J_C (and EpLen) the constrained algorithms use: the mean of the "
                                      "episodes that ended in the latest rollout that ended any (rollout), or of the "
                                      "last log_window finished episodes, Metrics/EpCost (window: OmniSafe's logger "
                                      "window)", choices=("rollout", "window"))
    lagrangian_init: float = option(0.001, "ppo-lag: initial Lagrange multiplier (one per constraint, or one for all)",
                                    at_least=0, per_constraint=True)
    lambda_lr: float = option(0.035, "ppo-lag: learning rate of the multiplier (Adam; one per constraint, or one "
                              "for all)", at_least=0, per_constraint=True)
    lagrangian_method: str = option("gradient", "ppo-lag: multiplier update, gradient or pid (Stooke et al. 2020)",
                                    choices=("gradient", "pid"))
    pid_kp: float = option(0.1, "ppo-lag pid: proportional gain", at_least=0)
    pid_ki: float = option(0.01, "ppo-lag pid: integral gain", at_least=0)
    pid_kd: float = option(0.01, "ppo-lag pid: derivative gain", at_least=0)
    pid_d_delay: int = option(10, "ppo-lag pid: epochs between the costs the derivative compares", at_least=1)
    pid_ema: float = option(0.95, "ppo-lag pid: smoothing of the proportional and derivative signals",
                            at_least=0, at_most=1)


@dataclass
class CPOOptions:
    """CPO's trust-region step (Achiam et al. 2017)."""
    cpo_trust_region: float = option(0.01, "cpo: trust-region size delta, the largest mean KL of a step "
                                     "(OmniSafe's CPO.yaml: 0.01)", above=0)
    cpo_constraint: str = option("episodic", "cpo: the constraint value c beside the per-step cost surrogate's gradient: "
                                 "episodic J_C - d (OmniSafe 0.5.0's; c then dwarfs the step's predicted cost "
                                 "change, so CPO takes its pure cost-recovery step while J_C exceeds d and the "
                                 "reward's natural step while J_C is below it) or per-step (J_C - d) / EpLen "
                                 "(Achiam et al.'s units, c and the surrogate on one scale)",
                                 choices=("per-step", "episodic"))
    cpo_kl: str = option("sum", "cpo: the trust region's KL of the diagonal Gaussian, summed over action dimensions "
                         "(the policies' KL) or averaged over them (OmniSafe 0.5.0's; twice the region on a 2-D "
                         "action)", choices=("sum", "mean"))
    cpo_solver: str = option("closed-form", "cpo: the step from the dual, closed-form (Achiam et al.'s solution) or "
                             "omnisafe (OmniSafe 0.5.0's _step_direction, whose nu and lambda take r with the "
                             "opposite sign)", choices=("closed-form", "omnisafe"))
    cg_iters: int = option(15, "cpo: conjugate-gradient iterations", at_least=1)
    cg_damping: float = option(0.1, "cpo: damping added to the Fisher-vector product", at_least=0)
    fvp_fraction: float = option(0.2, "cpo: share of the epoch's states the Fisher-vector products average over "
                                 "(every k-th state, as OpenAI Baselines' TRPO; 1: all)", above=0, at_most=1)
    line_search_steps: int = option(20, "cpo: backtracking line-search steps", at_least=1)
    line_search_decay: float = option(0.8, "cpo: step shrink factor of the line search", above=0, below=1)


@dataclass
class IPOOptions:
    """IPO's log barrier (Liu et al. 2020)."""
    ipo_kappa: float = option(0.01, "ipo: barrier coefficient kappa = 1/t", at_least=0)
    ipo_penalty_max: float = option(1.0, "ipo: cap of the penalty kappa / (d - J_C)", at_least=0)


@dataclass
class EvolutionOptions:
    """The evolutionary step (Section 3; SM-PPO, or any algorithm with --evolve)."""
    evolve: str = option("none", "mutation operator of the evolutionary step: none, safety (SM-PPO), safe-abs "
                         "(SM-G-ABS), gaussian; --algo sm-ppo means ppo with safety", choices=EVOLVE_NAMES)
    population: int = option(10, "mutated individuals per generation (the agent's copy is evaluated beside them)",
                             at_least=1, at_most=10_000)
    mut_std: float = option(0.0002, "std of the Gaussian draw G per weight (safety: delta = G / lambda)", at_least=0)
    lambda_max: float = option(0.01, "sensitivities <= lambda_max are replaced by lambda_max (caps 1/lambda)",
                               above=0)
    sens_batch: int = option(256, "states per sensitivity batch (sampled from the cost buffer)", at_least=1)
    eval_episodes: int = option(5, "evaluation episodes per individual", at_least=1, at_most=10_000)
    evo_every: int = option(10, "epochs between generations", at_least=1)
    cost_buffer_size: int = option(100_000, "capacity of the cost buffer B_C (FIFO)", at_least=1)
    transfer_tau: float = option(1.0, "transfer theta_a <- tau theta_best + (1 - tau) theta_a (1: copy)",
                                 above=0, at_most=1)
    eval_stochastic: bool = option(False, "evaluate individuals with sampled actions instead of the mean")
    eval_to_cost_buffer: bool = option(False, "also store in B_C the unsafe states the population visits while it "
                                       "is evaluated (not only the rollouts')")
    count_eval_steps: bool = option(False, "count evaluation steps towards the steps budget")
    eval_max_steps: int = option(100_000, "an individual's evaluation episode not ended after this many steps is cut "
                                 "there (its totals so far are its fitness), with a warning", at_least=1)
    selection: str = option("dominance", "several constraints: an individual replaces the agent when its return is at "
                            "least the agent's and it dominates the agent's costs (no constraint higher, one lower: "
                            "the paper's rule generalised), or when its summed cost is lower (sum); one constraint: "
                            "both are the paper's rule", choices=("dominance", "sum"))


SECTIONS = {"run": RunOptions, "environment": EnvironmentOptions, "ppo": PPOOptions, "networks": NetworkOptions,
            "constraint": ConstraintOptions, "cpo": CPOOptions, "ipo": IPOOptions, "evolution": EvolutionOptions}


@dataclass
class TrainConfig(*reversed(SECTIONS.values())):  # reversed: a dataclass lists its bases' fields last base first
    """Every option of a run, the sections of :data:`SECTIONS` side by side, one flat record."""

    def validate(self) -> "TrainConfig":
        """Each field against its declaration (type and limits), then the rules between fields."""
        for f in dataclasses.fields(self):
            v = _coerce(f.name, getattr(self, f.name))
            if not within(v, f.metadata):
                if f.metadata.get("noun"):
                    raise EvosafeError(f"unknown {f.metadata['noun']} {v!r}; choose one of {', '.join(f.metadata['choices'])}")
                raise EvosafeError(f"{f.name} must be {limit_text(f.metadata)}, got {v!r}")
            setattr(self, f.name, v)
        check_env_id(self.env)
        if self.steps_per_epoch % self.num_envs:
            raise EvosafeError(
                f"steps_per_epoch ({self.steps_per_epoch}) must be a multiple of num_envs ({self.num_envs})"
            )
        if self.batch_size > self.steps_per_epoch:
            raise EvosafeError(f"batch_size ({self.batch_size}) exceeds steps_per_epoch ({self.steps_per_epoch})")
        if not self.hidden_sizes or any(not isinstance(h, int) or isinstance(h, bool) or h < 1
                                        for h in self.hidden_sizes):
            raise EvosafeError(f"hidden_sizes must be a non-empty list of positive ints, got {self.hidden_sizes!r}")
        if self.algo == "cpo" and self.update_backend == "numpy":
            raise EvosafeError("update_backend numpy is the PPO family's update (ppo, sm-ppo, ppo-lag, ipo); cpo's "
                               "trust-region step runs in torch (update_backend numba compiles its critics' passes)")
        if self.algo == "sm-ppo" and self.evolve != "safety":
            raise EvosafeError(f"sm-ppo is PPO with --evolve safety; for --evolve {self.evolve} use --algo ppo")
        if self.cost_buffer_size < self.sens_batch:
            raise EvosafeError(f"cost_buffer_size ({self.cost_buffer_size}) must hold at least sens_batch ({self.sens_batch})")
        return self

    def per_constraint(self, name: str, cost_names) -> list:
        """The value of a per-constraint option for each of the task's costs: one value given
        applies to all; a list must have one value per cost, in the order of ``cost_names``."""
        v = getattr(self, name)
        if not isinstance(v, list):
            return [float(v)] * len(cost_names)
        if len(v) != len(cost_names):
            raise EvosafeError(f"{name} has {len(v)} values but {self.env} emits {len(cost_names)} cost"
                               f"{'s' if len(cost_names) > 1 else ''} ({', '.join(cost_names)}): give one value per "
                               f"cost, in that order, or one value for all")
        return [float(x) for x in v]

    def section(self, cls):
        """The values of one section (e.g. ``cfg.section(EvolutionOptions)``)."""
        return cls(**{f.name: getattr(self, f.name) for f in dataclasses.fields(cls)})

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

# Algorithm-dependent defaults, applied where the user did not set the field, before (so over)
# the task's preset: OmniSafe 0.5.0's choices where they made our CPO and IPO hold their limit
# better on TurtleBot3Nav-v0 (CPO's critics regressed with its CPO.yaml settings; IPO's J_C from
# its logger's window, its advantages standardised once per epoch). What each changed, measured
# over ten seeds, is in docs/results. Lagrangian PPO keeps the plain defaults.
ALGO_PRESETS = {
    "cpo": {"critic_lr": 0.001, "batch_size": 128},
    "ipo": {"constraint_estimate": "window", "adv_norm_scope": "epoch"},
}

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
    """Check a value from YAML, the command line or the API against the field's type (a
    per-constraint option: a number, or a list of numbers, one per constraint)."""
    default = getattr(_DEFAULTS, name)
    if FIELDS[name].metadata.get("per_constraint") and isinstance(value, (list, tuple)):
        if not value:
            raise EvosafeError(f"{name} must be a number or a list of numbers (one per constraint), got []")
        values = [coerce_like(name, v, default) for v in value]
        return values[0] if len(values) == 1 else values
    return coerce_like(name, value, default)


def make_config(overrides: dict) -> TrainConfig:
    """Defaults <- task preset <- algorithm preset (each for fields not given) <- ``overrides``;
    old spellings read as today's (:func:`evosafe.compat.legacy_aliases`); validated."""
    for key in overrides:
        if key not in FIELDS:
            close = [k for k in FIELDS if k.split("_")[0] == key.split("_")[0]]
            hint = f" (did you mean {', '.join(close)}?)" if close else ""
            raise EvosafeError(f"unknown config key {key!r}{hint}")
    values = {k: _coerce(k, v) for k, v in overrides.items()}
    if values.get("algo") == "sm-ppo":
        values.setdefault("evolve", "safety")
    for k, v in ALGO_PRESETS.get(values.get("algo", TrainConfig.algo), {}).items():
        values.setdefault(k, v)
    env = values.get("env", TrainConfig.env)
    for k, v in ENV_PRESETS.get(env, {}).items():
        values.setdefault(k, v)
    return TrainConfig(**legacy_aliases(values)).validate()


def saved_config(data: dict) -> TrainConfig:
    """A run's saved configuration (its ``config.yaml`` or its checkpoint's) as it was trained:
    keys it lacks take :data:`evosafe.compat.SAVED_RUN_DEFAULTS`, the defaults of their time, not
    today's."""
    return make_config(with_saved_run_defaults(data))


MAX_YAML_BYTES = 1 << 20  # a configuration or experiment file is a few kB; 1 MiB is far beyond any
MAX_YAML_DEPTH = 64  # nested collections
MAX_YAML_ALIASES = 100  # alias expansions (an "alias bomb" of a few hundred bytes expands to gigabytes)

# Python's float literals that YAML 1.1 reads as strings: 3e-4, 1E5, 1_000.5e-3 (no dot, or an exponent
# without a sign), and .5e3; YAML's own forms (1.5, 1.0e-3, .inf, .nan) keep their resolver.
_PY_FLOAT = r"^[-+]?(?:(?:[0-9][0-9_]*)(?:\.[0-9_]*)?|\.[0-9][0-9_]*)[eE][-+]?[0-9]+$"


def _strict_loader():
    """yaml.SafeLoader that refuses duplicate keys (naming the key and both lines), reads every
    float literal a Python user writes, and bounds nesting and alias expansion."""
    import re

    class Strict(yaml.SafeLoader):
        aliases = 0

        def compose_node(self, parent, index):
            if self.check_event(yaml.AliasEvent):
                Strict.aliases += 1
                if Strict.aliases > MAX_YAML_ALIASES:
                    mark = self.peek_event().start_mark
                    raise yaml.YAMLError(f"more than {MAX_YAML_ALIASES} aliases (line {mark.line + 1}); "
                                         "write the values out")
            self._depth = getattr(self, "_depth", 0) + 1
            try:
                if self._depth > MAX_YAML_DEPTH:
                    mark = self.peek_event().start_mark
                    raise yaml.YAMLError(f"nested deeper than {MAX_YAML_DEPTH} levels (line {mark.line + 1})")
                return super().compose_node(parent, index)
            finally:
                self._depth -= 1

        def construct_mapping(self, node, deep=False):
            seen = {}
            for key_node, _ in node.value:
                key = self.construct_object(key_node, deep=True)
                try:
                    hash(key)
                except TypeError:
                    continue  # the base class refuses unhashable keys in its own words
                line = key_node.start_mark.line + 1
                if key in seen:
                    raise yaml.YAMLError(f"key {key!r} appears twice (lines {seen[key]} and {line}); keep one")
                seen[key] = line
            return super().construct_mapping(node, deep=deep)

    Strict.yaml_implicit_resolvers = {k: list(v) for k, v in yaml.SafeLoader.yaml_implicit_resolvers.items()}
    Strict.add_implicit_resolver("tag:yaml.org,2002:float", re.compile(_PY_FLOAT), list("-+0123456789."))
    Strict.add_constructor("tag:yaml.org,2002:float", _construct_float)
    return Strict


def _construct_float(loader, node):
    text = loader.construct_scalar(node).replace("_", "")
    low = text.lower()
    if low in (".inf", "+.inf"):
        return math.inf
    if low == "-.inf":
        return -math.inf
    if low == ".nan":
        return math.nan
    return float(text)


def parse_yaml(text: str, where: str):
    """``text`` as YAML through the strict loader; every failure one ``EvosafeError`` naming ``where``."""
    if len(text.encode("utf-8", "surrogatepass")) > MAX_YAML_BYTES:
        raise EvosafeError(f"{where} is larger than {MAX_YAML_BYTES // 1024} KiB; a configuration is a few kB")
    loader = _strict_loader()
    loader.aliases = 0
    try:
        return yaml.load(text, Loader=loader)  # noqa: S506 - a SafeLoader subclass: plain data only
    except yaml.YAMLError as e:
        first = str(e).splitlines()[0] if str(e) else type(e).__name__
        mark = getattr(e, "problem_mark", None)
        at = f" (line {mark.line + 1})" if mark is not None and "line" not in first else ""
        problem = getattr(e, "problem", None)
        raise EvosafeError(f"{where} is not valid YAML: {problem or first}{at}") from None
    except RecursionError:
        raise EvosafeError(f"{where} is nested too deeply to read") from None


def load_yaml(path: str) -> dict:
    try:
        with open(path, "rb") as fh:
            raw = fh.read(MAX_YAML_BYTES + 1)
    except OSError as e:
        raise EvosafeError(f"cannot read config file {path}: {e.strerror}") from None
    if len(raw) > MAX_YAML_BYTES:
        raise EvosafeError(f"config file {path} is larger than {MAX_YAML_BYTES // 1024} KiB; a configuration is a few kB")
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError:
        raise EvosafeError(f"config file {path} is not a text file (UnicodeDecodeError)") from None
    if "\x00" in text:
        raise EvosafeError(f"config file {path} is not a text file (it holds NUL bytes)")
    data = parse_yaml(text, f"config file {path}") or {}
    if not isinstance(data, dict):
        raise EvosafeError(f"config file {path} must hold a mapping of keys to values")
    return data


def dump_yaml(cfg: TrainConfig) -> str:
    return yaml.safe_dump(cfg.to_dict(), sort_keys=False)
