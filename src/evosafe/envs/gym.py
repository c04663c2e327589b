"""Any Gymnasium environment with a cost signal behind evosafe's batched API.

``make_env`` comes here for an id registered with Gymnasium (``gymnasium.make``) and for an
entry point ``package.module:factory`` (a class or a function returning a ``gymnasium.Env``); the
remaining keyword options go to ``gymnasium.make`` or to the factory. The cost of a step is, in
this order of precedence:

* the sixth element of the step, where the environment steps like Safety-Gymnasium
  (``obs, reward, cost, terminated, truncated, info``);
* ``info[cost_key]`` (default ``"cost"``: the convention of Safety-Gymnasium's Gymnasium wrappers
  and of ``evosafe/TurtleBot3Nav-v0``);
* ``cost_key(obs, reward, terminated, truncated, info)`` where ``cost_key`` is a callable, or a
  ``"module:function"`` string naming one (the form a run's ``config.yaml`` can hold).

Several constraints (k > 1 named costs, each with its own limit): ``cost_key`` a list of keys or
callables (one constraint each, named by the key or the function's name), or one ``cost_key``
whose value is a mapping name -> cost or a sequence of k numbers (named by the option
``cost_names``, e.g. ``cost_names=collision,speed``, else ``cost0``, ``cost1``, ...).
``cost_names`` also renames the constraints of a list. The layout seen at the first step is the
layout of every step: a cost vector that changes length or names, or holds NaN, is refused in one
line naming the constraint.

A step without a cost is an error naming the environment and its options, never a cost of 0.
The environment is built and stepped once in this process before anything else happens, so a
missing cost, a refused space or a non-finite observation is reported up front.

Spaces: actions must be a flat ``Box`` (the policies are Gaussian); observations a flat ``Box``,
or a ``Dict`` / ``Tuple`` of ``Box`` es, which is flattened with Gymnasium's
``FlattenObservation`` (the policy sees one vector; ``flatten_obs=False`` refuses such spaces
instead). Anything else is refused naming the space.

The sub-environments are Gymnasium's own vector environments: ``SyncVectorEnv`` in this process
(``vector_backend="sync"``, the default) or ``AsyncVectorEnv``, one worker process per
sub-environment (``"process"``). Gymnasium resets a finished sub-environment inside the step; the
final observation and the last step's cost are taken from its ``final_info``. Gymnasium cannot
save a Python environment's internal state, so a resumed run starts fresh episodes (the trainer
says so), as on Safety-Gymnasium.
"""

from __future__ import annotations

import importlib
import os
import sys

import numpy as np
from gymnasium import spaces

from ..errors import EvosafeError
from ..names import check_name
from .base import VecEnv, mujoco_bytes

_COST = "evosafe_cost"  # the private info key the cost travels under through the vector env
OWN_OPTIONS = ("cost_key", "cost_names", "vector_backend", "flatten_obs")


def resolve_entry_point(text: str, what: str = "entry point"):
    """``"package.module:attr"`` -> the object; the working directory is importable (as for
    ``python -m``), so a file ``my_task.py`` beside the user is ``my_task:MyTask``."""
    module, _, attr = text.partition(":")
    if not module or not attr:
        raise EvosafeError(f"{what} {text!r} must have the form package.module:name")
    if module.startswith(".") or any(not part.isidentifier() for part in module.split(".")):
        raise EvosafeError(f"{what} {text!r}: {module!r} is not an importable module name (give it as "
                           "package.module:name, without a leading dot)")
    if os.getcwd() not in sys.path:
        sys.path.insert(0, os.getcwd())
    try:
        obj = importlib.import_module(module)
    except ImportError as e:
        raise EvosafeError(f"{what} {text!r}: cannot import {module}: {e}") from None
    except Exception as e:  # noqa: BLE001 - the module's own code failed while importing
        raise EvosafeError(f"{what} {text!r}: importing {module} raised {type(e).__name__}: {e}") from None
    for part in attr.split("."):
        if not hasattr(obj, part):
            raise EvosafeError(f"{what} {text!r}: {module} has no attribute {attr!r}")
        obj = getattr(obj, part)
    return obj


def callable_name(fn) -> str | None:
    """``"module:qualname"`` of an importable function, else None (lambdas, closures)."""
    module, qual = getattr(fn, "__module__", None), getattr(fn, "__qualname__", "")
    if not module or "<" in qual or module == "__main__":
        return None
    try:
        return f"{module}:{qual}" if resolve_entry_point(f"{module}:{qual}") is fn else None
    except EvosafeError:
        return None


def is_gym_id(env_id) -> bool:
    """Whether ``make_env`` would take ``env_id`` here (an entry point, or a Gymnasium id)."""
    if not isinstance(env_id, str):
        return False
    if ":" in env_id:
        return True
    import gymnasium

    return env_id in gymnasium.registry


def _cost_getter(cost_key):
    if callable(cost_key):
        return cost_key
    if not isinstance(cost_key, str) or not cost_key:
        raise EvosafeError(f"cost_key must be an info key, a callable or 'module:function', got {cost_key!r}")
    if ":" in cost_key:
        fn = resolve_entry_point(cost_key, "cost_key")
        if not callable(fn):
            raise EvosafeError(f"cost_key {cost_key!r} does not name a callable")
        return fn
    return None


def _describe(env_id, options) -> str:
    opts = ", ".join(f"{k}={v!r}" for k, v in options.items())
    return f"{env_id}" + (f" (options: {opts})" if opts else "")


def _getter_name(key) -> str:
    """A constraint's default name: its info key, or its function's name."""
    if isinstance(key, str):
        return key.rpartition(":")[2].rpartition(".")[2] if ":" in key else key
    return getattr(key, "__name__", "cost")


def _cost_vector(value, where: str):
    """``value`` of a step's cost as ``(names or None, floats)``: a mapping name -> cost or a
    sequence (several constraints), or a number (one)."""
    if isinstance(value, dict):
        names = [str(k) for k in value]
        try:
            return names, [float(v) for v in value.values()]
        except (TypeError, ValueError):
            raise EvosafeError(f"{where}: every cost of the mapping must be a number, got {value!r}") from None
    if isinstance(value, (list, tuple, np.ndarray)) and np.ndim(value) == 1:
        try:
            return None, [float(v) for v in value]
        except (TypeError, ValueError):
            raise EvosafeError(f"{where}: every cost of the sequence must be a number, got {value!r}") from None
    try:
        return None, float(value)
    except (TypeError, ValueError):
        raise EvosafeError(f"{where}: the step's cost must be a number, got {value!r}") from None


class _WithCost:
    """Wraps one environment so that every step's cost is in ``info[_COST]``.

    Defined as a ``gymnasium.Wrapper`` subclass at first use (keeping this module's import light).
    """

    cls = None

    @classmethod
    def wrap(cls, env, cost_key, name, cost_names=None):
        if cls.cls is None:
            import gymnasium

            class WithCost(gymnasium.Wrapper):
                def __init__(self, env, cost_key, name, cost_names=None):
                    super().__init__(env)
                    keys = list(cost_key) if isinstance(cost_key, (list, tuple)) else [cost_key]
                    self._keys = keys
                    self._fns = [_cost_getter(k) for k in keys]
                    self._name = name
                    self._given_names = cost_names  # the option, if any
                    self.cost_names = None  # the constraints' names, fixed at the first step (k > 1)

                def _one(self, key, fn, obs, reward, terminated, truncated, info):
                    if fn is not None:
                        try:
                            return fn(obs, reward, terminated, truncated, info)
                        except EvosafeError:
                            raise
                        except Exception as e:  # noqa: BLE001 - the user's function: its failure in one line
                            raise EvosafeError(
                                f"{self._name}: the cost function {getattr(fn, '__name__', fn)!s} raised "
                                f"{type(e).__name__}: {e} (it is called as f(obs, reward, terminated, truncated, "
                                "info))") from None
                    if isinstance(info, dict) and key in info:
                        return info[key]
                    raise EvosafeError(
                        f"{self._name}: no cost in the step: the environment returns 5 values and its info "
                        f"has no {key!r} key (keys: {', '.join(map(str, info)) or 'none'}); give "
                        "env option cost_key=KEY, or a callable / 'module:function' computing it")

                def step(self, action):
                    out = self.env.step(action)
                    if len(out) == 6:
                        obs, reward, cost, terminated, truncated, info = out
                        values = [cost]
                    else:
                        obs, reward, terminated, truncated, info = out
                        values = [self._one(k, f, obs, reward, terminated, truncated, info)
                                  for k, f in zip(self._keys, self._fns)]
                    info = dict(info)
                    if len(values) > 1:  # several cost keys: one constraint each
                        names = [_getter_name(k) for k in self._keys]
                        costs = [_cost_vector(v, self._name)[1] for v in values]
                        if any(isinstance(c, list) for c in costs):
                            raise EvosafeError(f"{self._name}: with several cost keys each must give one number")
                    else:
                        names, costs = _cost_vector(values[0], self._name)
                    if isinstance(costs, float):
                        info[_COST] = costs
                        return obs, reward, terminated, truncated, info
                    self._check_layout(names, costs)
                    for j, c in enumerate(costs):
                        info[f"{_COST}/{j}"] = c
                    info[_COST] = float(sum(costs))
                    return obs, reward, terminated, truncated, info

                def _check_layout(self, names, costs):
                    """The first step fixes the constraints' count and names; later steps must agree."""
                    given = self._given_names
                    if self.cost_names is None:
                        if given is not None and len(given) != len(costs):
                            raise EvosafeError(f"{self._name}: cost_names names {len(given)} costs but the step's "
                                               f"cost vector has {len(costs)}")
                        self.cost_names = tuple(given or names or [f"cost{j}" for j in range(len(costs))])
                        for n in self.cost_names:  # each becomes a column and a table cell
                            try:
                                check_name(n, "constraint", folder=False)
                            except EvosafeError as e:
                                raise EvosafeError(f"{self._name}: {e} (name them with the env option cost_names)") \
                                    from None
                        self._seen_names = names
                    elif len(costs) != len(self.cost_names) or (names is not None and names != self._seen_names):
                        raise EvosafeError(f"{self._name}: the cost vector changed: {len(self.cost_names)} costs "
                                           f"({', '.join(self.cost_names)}) at the first step, now "
                                           f"{len(costs)}{' (' + ', '.join(names) + ')' if names else ''}")
                    for n, c in zip(self.cost_names, costs):
                        if not np.isfinite(c):
                            raise EvosafeError(f"{self._name}: cost {n!r} is {c} in a step; every cost must be finite")

            cls.cls = WithCost
        return cls.cls(env, cost_key, name, cost_names)


def _flat_box(space) -> bool:
    return isinstance(space, spaces.Box) and len(space.shape) == 1


def _flattenable(space) -> bool:
    if isinstance(space, spaces.Dict):
        return all(_flattenable(s) for s in space.spaces.values())
    if isinstance(space, spaces.Tuple):
        return all(_flattenable(s) for s in space.spaces)
    return isinstance(space, spaces.Box)


def _env_factory(env_id: str, kwargs: dict, cost_key, flatten: bool, name: str, cost_names=None):
    """A function building one wrapped sub-environment (picklable enough for worker processes:
    it closes over strings and plain options only)."""

    def make():
        import gymnasium

        if ":" in env_id:
            factory = resolve_entry_point(env_id)
            if not callable(factory):
                raise EvosafeError(f"entry point {env_id!r} is not a class or a function")
            try:
                env = factory(**kwargs)
            except TypeError as e:
                raise EvosafeError(f"{name}: the factory refused its options: {e}") from None
            except EvosafeError:
                raise
            except Exception as e:  # noqa: BLE001 - the user's factory failed: say so in one line
                raise EvosafeError(f"{name}: the factory raised {type(e).__name__}: {e}") from None
            if not isinstance(env, gymnasium.Env):
                raise EvosafeError(f"entry point {env_id!r} returned {type(env).__name__}, not a gymnasium.Env")
        else:
            try:  # Gymnasium's passive checker refuses six-value steps; the probe below checks instead
                env = gymnasium.make(env_id, **{"disable_env_checker": True, **kwargs})
            except TypeError as e:
                raise EvosafeError(f"{name}: the environment refused its options: {e}") from None
            except gymnasium.error.Error as e:
                raise EvosafeError(f"{name}: {e}") from None
        if flatten and not _flat_box(env.observation_space) and isinstance(env.observation_space, (spaces.Dict, spaces.Tuple)):
            env = gymnasium.wrappers.FlattenObservation(env)
        return _WithCost.wrap(env, cost_key, name, cost_names)

    return make


class GymVecEnv(VecEnv):
    """``num_envs`` copies of a Gymnasium environment, stepped as one batch through Gymnasium's
    vector environments. Options: ``cost_key`` (default ``"cost"``), ``vector_backend``
    (``"sync"`` or ``"process"``), ``flatten_obs`` (default True); the rest go to the environment.
    """

    def __init__(self, env_id: str, num_envs: int = 1, seed=None, **options):
        import gymnasium

        cost_key = options.pop("cost_key", "cost")
        cost_names = options.pop("cost_names", None)
        if cost_names is not None:
            if isinstance(cost_names, str):
                cost_names = [n.strip() for n in cost_names.split(",")]
            if (not isinstance(cost_names, (list, tuple)) or not all(isinstance(n, str) and n for n in cost_names)
                    or len(set(cost_names)) != len(cost_names)):
                raise EvosafeError(f"{env_id}: cost_names must be distinct names separated by commas, got {cost_names!r}")
            cost_names = [check_name(n, f"{env_id}: cost_names:", folder=False) for n in cost_names]
        backend = options.pop("vector_backend", "sync")
        flatten = options.pop("flatten_obs", True)
        name = _describe(env_id, {**options, **({"cost_key": cost_key} if cost_key != "cost" else {})})
        if backend not in ("sync", "process"):
            raise EvosafeError(f"{env_id}: vector_backend must be 'sync' or 'process', got {backend!r}")
        if not isinstance(flatten, bool):
            raise EvosafeError(f"{env_id}: flatten_obs must be true or false, got {flatten!r}")
        for key in cost_key if isinstance(cost_key, (list, tuple)) else [cost_key]:
            _cost_getter(key)  # a malformed cost_key fails here
        if isinstance(cost_key, (list, tuple)) and not cost_key:
            raise EvosafeError(f"{env_id}: cost_key names no cost")
        make = _env_factory(env_id, dict(options), cost_key, flatten, name, cost_names)
        probe = make()  # built and stepped once here: spaces, the cost and finiteness checked now
        try:
            obs_space, act_space = probe.observation_space, probe.action_space
            if not _flat_box(act_space):
                raise EvosafeError(f"{name}: the action space must be a flat Box (continuous actions; the policies are "
                                   f"Gaussian), got {act_space}")
            if not _flat_box(obs_space):
                hint = (" (a Dict or Tuple of Boxes is flattened unless flatten_obs=False)"
                        if isinstance(obs_space, (spaces.Dict, spaces.Tuple)) and _flattenable(obs_space) else "")
                raise EvosafeError(f"{name}: the observation space must be a flat Box{hint}, got {obs_space}")
            obs, _ = probe.reset(seed=0)
            if np.shape(obs) != obs_space.shape:
                raise EvosafeError(f"{name}: reset returned an observation of shape {np.shape(obs)}, but its observation "
                                   f"space says {obs_space.shape}")
            if not np.isfinite(np.asarray(obs, dtype=np.float64)).all():
                raise EvosafeError(f"{name}: the first observation is not finite (observation space {obs_space})")
            low = np.where(np.isfinite(act_space.low), act_space.low, -1.0)
            high = np.where(np.isfinite(act_space.high), act_space.high, 1.0)
            try:
                stepped = probe.step(((low + high) / 2).astype(act_space.dtype))
                if np.shape(stepped[0]) != obs_space.shape:
                    raise EvosafeError(f"{name}: step returned an observation of shape {np.shape(stepped[0])}, but its "
                                       f"observation space says {obs_space.shape}")
            except EvosafeError:
                raise
            except ValueError as e:  # e.g. a six-value step unpacked by Gymnasium's TimeLimit
                raise EvosafeError(f"{name}: its first step failed: {e} (a six-value step cannot pass Gymnasium's "
                                   "wrappers such as TimeLimit: register it without max_episode_steps, or give "
                                   "it as an entry point)") from None
            self.max_episode_steps = probe.spec.max_episode_steps if probe.spec else None
            self._sim_bytes = mujoco_bytes(probe)
            names = probe.cost_names  # set by the probe's step where the task gives several costs
        finally:
            probe.close()
        self.env_id = env_id
        super().__init__(num_envs, spaces.Box(obs_space.low.astype(np.float32), obs_space.high.astype(np.float32),
                                              dtype=np.float32),
                         spaces.Box(act_space.low.astype(np.float32), act_space.high.astype(np.float32), dtype=np.float32))
        self._act_dtype = act_space.dtype
        self.backend = backend
        if names is not None:
            self.set_cost_names(names)
        fns = [make] * num_envs
        self._vec = (gymnasium.vector.SyncVectorEnv(fns) if backend == "sync"
                     else gymnasium.vector.AsyncVectorEnv(fns, context="spawn"))
        self._seed = seed
        self._started = False

    def _seeds(self, seed):
        if seed is None and not self._started:
            seed = self._seed
        return None if seed is None else self.expand_seed(seed)

    def reset(self, seed=None):
        """Reset every sub-env; ``seed`` an int (env i gets seed + i) or one int per env."""
        obs, _ = self._vec.reset(seed=self._seeds(seed))
        self._started = True
        self._clear_tallies()
        return np.asarray(obs, dtype=np.float32), {}

    def step(self, actions):
        if not self._started:
            raise EvosafeError(f"{self.env_id}: call reset() before step()")
        a = self.check_actions(actions).astype(self._act_dtype, copy=False)
        obs, reward, terminated, truncated, info = self._vec.step(a)
        obs = np.asarray(obs, dtype=np.float32)
        done = terminated | truncated
        cost = np.array(info[_COST], dtype=np.float64) if _COST in info else np.zeros(self.num_envs)
        k = self.num_costs
        costs = None
        if k > 1:
            costs = np.stack([np.asarray(info.get(f"{_COST}/{j}", np.zeros(self.num_envs)), dtype=np.float64)
                              for j in range(k)], axis=1)
        final = obs.copy()
        for i in np.flatnonzero(done):  # reset inside the step: the last step's info is final_info
            cost[i] = info["final_info"][i][_COST]
            if k > 1:
                costs[i] = [info["final_info"][i][f"{_COST}/{j}"] for j in range(k)]
            final[i] = info["final_observation"][i]
        reward = np.asarray(reward, dtype=np.float64)
        out = self._tally(reward, cost, done, costs)
        out["final_obs"] = final
        return obs, reward, cost, np.asarray(terminated, bool), np.asarray(truncated, bool), out

    def bytes_per_env(self) -> int:
        """The base class's count and, for a MuJoCo environment, its model and data buffers."""
        return super().bytes_per_env() + self._sim_bytes

    def render(self, index: int = 0) -> np.ndarray:
        if self.backend != "sync":
            raise EvosafeError(f"{self.env_id}: rendering needs vector_backend='sync'")
        return self._vec.envs[index].render()

    def close(self) -> None:
        self._vec.close()
