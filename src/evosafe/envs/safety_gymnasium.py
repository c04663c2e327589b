"""Safety-Gymnasium tasks (``SafetyDoggoGoal1-v0`` and every other id) behind evosafe's batched API.

Three things live here, each solved from inside evosafe without touching site-packages:

1. **Python 3.11 compatibility.** safety-gymnasium 1.0.0 declares dataclass fields with NumPy
   arrays as defaults (``color: np.array = COLOR['hazard']``). Python 3.11's ``dataclasses``
   rejects unhashable defaults, so ``import safety_gymnasium`` fails. :func:`patch_dataclasses`
   wraps ``dataclasses._get_field`` so that, for classes of safety_gymnasium only, an array default
   becomes a ``default_factory`` returning a copy of it (each instance gets its own array, which
   is what the library assumed anyway).
2. **Skybox stripping.** Safety-Gymnasium recompiles its world XML on every ``reset()``, and about
   1.1 s of that goes to decoding the six skybox images, which only matter for rendering. When no
   rendering is asked for, the skybox texture is removed from the XML before MuJoCo compiles it;
   the physics is untouched (tested: a seeded episode gives identical rewards and costs).
3. **The observation fast path.** Each step, Safety-Gymnasium computes its pseudo-lidar with a
   Python loop over objects and then asserts the observation lies in its Dict space (gymnasium's
   ``Box.contains`` per key); together about a third of a SafetyPointGoal1 step. :func:`speed_up_obs`
   replaces the lidar with the same formula over all objects at once and the assert with a check
   of keys and shapes (finiteness is checked by the rollout every step); observations are
   bit-identical (tested over seeded episodes).
4. **The vector adapter.** :class:`SafetyGymVecEnv` steps its sub-environments in this process
   (``vector_backend="sync"``) or in worker processes (``"process"``), with automatic reset and
   the final observation kept for bootstrapping.
"""

from __future__ import annotations

import contextvars
import dataclasses
import multiprocessing as mp
import os
import re
import traceback
import warnings

import numpy as np
from gymnasium import spaces

from ..errors import EvosafeError
from .base import VecEnv

# -- 1. dataclass defaults ---------------------------------------------------------------------

_original_get_field = dataclasses._get_field


def _get_field_allowing_arrays(cls, a_name, a_type, *args):
    if cls.__module__.startswith("safety_gymnasium"):
        default = cls.__dict__.get(a_name, dataclasses.MISSING)
        value = default.default if isinstance(default, dataclasses.Field) else default
        if isinstance(value, np.ndarray):
            setattr(cls, a_name, dataclasses.field(default_factory=value.copy))
    return _original_get_field(cls, a_name, a_type, *args)


def patch_dataclasses() -> None:
    """Let safety_gymnasium's NumPy-array dataclass defaults through on Python 3.11 (idempotent)."""
    dataclasses._get_field = _get_field_allowing_arrays


# -- 2. skybox ---------------------------------------------------------------------------------

_strip_skybox = contextvars.ContextVar("evosafe_strip_skybox", default=False)
_SKYBOX = re.compile(r"<texture\b[^>]*\btype=\"skybox\"[^>]*?(?:/>|>\s*</texture>)")


def strip_skybox(xml: str) -> str:
    """The world XML without its skybox texture (the only asset no physics quantity depends on)."""
    return _SKYBOX.sub("", xml)


class _MjModelProxy:
    def __init__(self, real):
        self._real = real

    def from_xml_string(self, xml, *args, **kwargs):
        if _strip_skybox.get():
            xml = strip_skybox(xml)
        return self._real.from_xml_string(xml, *args, **kwargs)

    def __getattr__(self, name):
        return getattr(self._real, name)


class _MujocoProxy:
    """Stands for ``mujoco`` inside ``safety_gymnasium.world``; only MjModel.from_xml_string differs."""

    def __init__(self, real):
        self._real = real
        self.MjModel = _MjModelProxy(real.MjModel)

    def __getattr__(self, name):
        return getattr(self._real, name)


_module = None


def import_safety_gymnasium():
    """Import safety_gymnasium with both fixes in place; a clear error if it is not installed."""
    global _module
    if _module is not None:
        return _module
    patch_dataclasses()
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            import safety_gymnasium
            import safety_gymnasium.world as world
    except ModuleNotFoundError as e:
        raise EvosafeError(
            f"Safety-Gymnasium tasks need safety-gymnasium 1.0.0 ({e}); run `make install` "
            "or `pip install --no-deps safety-gymnasium==1.0.0` after installing evosafe"
        ) from None
    if not isinstance(world.mujoco, _MujocoProxy):
        world.mujoco = _MujocoProxy(world.mujoco)
    _module = safety_gymnasium
    return _module


def safety_gym_ids() -> list[str]:
    import_safety_gymnasium()
    from safety_gymnasium.utils.registration import safe_registry

    return sorted(k for k in safe_registry if k.startswith("Safety"))


# -- 3. observation fast path -------------------------------------------------------------------


def _lidar_pseudo_batched(task, positions) -> np.ndarray:
    """``BaseTask._obs_lidar_pseudo`` over all objects at once: egocentric XY, the bin of each
    angle, closeness ``exp(-gain d)`` or ``(max_d - d)/max_d``, the max per bin, and aliasing into
    the two neighbouring bins. Same floating-point operations per object as the original loop;
    a maximum does not depend on order, so the readings are bit-identical."""
    conf = task.lidar_conf
    obs = np.zeros(conf.num_bins)
    pos = np.array(positions, ndmin=2, dtype=np.float64)
    if pos.size == 0:
        return obs
    pos3 = np.zeros((pos.shape[0], 3))
    pos3[:, :2] = pos[:, :2]
    ego = np.matmul(pos3 - task.agent.pos, task.agent.mat)[:, :2]
    z = ego[:, 0] + 1j * ego[:, 1]
    dist = np.abs(z)
    angle = np.angle(z) % (np.pi * 2)
    bin_size = (np.pi * 2) / conf.num_bins
    bins = (angle / bin_size).astype(np.int64)
    if conf.max_dist is None:
        sensor = np.exp(-conf.exp_gain * dist)
    else:
        sensor = np.maximum(0, conf.max_dist - dist) / conf.max_dist
    np.maximum.at(obs, bins, sensor)
    if conf.alias:
        alias = (angle - bin_size * bins) / bin_size
        np.maximum.at(obs, (bins + 1) % conf.num_bins, alias * sensor)
        np.maximum.at(obs, (bins - 1) % conf.num_bins, (1 - alias) * sensor)
    return obs


class _ShapeCheckedDict(spaces.Dict):
    """The task's observation space with a cheap membership test: same keys, same shapes."""

    def contains(self, x) -> bool:
        return (isinstance(x, dict) and x.keys() == self.spaces.keys()
                and all(np.shape(x[k]) == sp.shape for k, sp in self.spaces.items()))


def speed_up_obs(env) -> None:
    """Install the observation fast path on one Safety-Gymnasium env (see the module docstring)."""
    task = env.unwrapped.task
    if task.lidar_conf.type == "pseudo":
        task._obs_lidar_pseudo = lambda positions: _lidar_pseudo_batched(task, positions)
    space = task.obs_info.obs_space_dict
    fast = _ShapeCheckedDict.__new__(_ShapeCheckedDict)
    fast.__dict__.update(space.__dict__)  # the same ordered sub-spaces: flattening is unchanged
    task.obs_info.obs_space_dict = fast


# -- 4. the vector adapter ---------------------------------------------------------------------

_OPTIONS = {"render_mode", "width", "height", "camera_name", "vector_backend", "num_workers", "strip_skybox",
            "fast_obs"}


def _make_one(env_id, make_kwargs, strip, fast_obs):
    sg = import_safety_gymnasium()
    env = sg.make(env_id, **make_kwargs)
    env._evosafe_strip = strip
    if fast_obs:
        speed_up_obs(env)
    return env


def _reset_one(env, seed):
    token = _strip_skybox.set(env._evosafe_strip)
    try:
        return env.reset(seed=seed)[0]
    finally:
        _strip_skybox.reset(token)


def _step_many(envs, actions):
    """Step each env once, resetting those whose episode ended; the per-env loop of MuJoCo tasks."""
    n = len(envs)
    out_obs, out_final = [], []
    rew, cost = np.zeros(n), np.zeros(n)
    term, trunc = np.zeros(n, bool), np.zeros(n, bool)
    for i, (env, a) in enumerate(zip(envs, actions)):
        obs, rew[i], cost[i], term[i], trunc[i], _ = env.step(a)
        out_final.append(obs)
        if term[i] or trunc[i]:
            obs = _reset_one(env, None)
        out_obs.append(obs)
    return np.stack(out_obs), rew, cost, term, trunc, np.stack(out_final)


def _worker(conn, env_id, count, make_kwargs, strip, fast):
    try:
        envs = [_make_one(env_id, make_kwargs, strip, fast) for _ in range(count)]
        conn.send(("ok", None))
    except Exception:  # noqa: BLE001 - reported to the parent, which raises
        conn.send(("error", traceback.format_exc()))
        return
    while True:
        cmd, data = conn.recv()
        try:
            if cmd == "reset":
                result = np.stack([_reset_one(e, s) for e, s in zip(envs, data)])
            elif cmd == "step":
                result = _step_many(envs, data)
            elif cmd == "render":
                result = envs[data].render()
            elif cmd == "close":
                for e in envs:
                    e.close()
                conn.send(("ok", None))
                return
            conn.send(("ok", result))
        except Exception:  # noqa: BLE001
            conn.send(("error", traceback.format_exc()))


class SafetyGymVecEnv(VecEnv):
    """``num_envs`` copies of a Safety-Gymnasium task stepped as one batch.

    Options: ``render_mode`` (None or ``"rgb_array"``), ``width``/``height``/``camera_name`` of
    rendered frames, ``vector_backend`` (``"sync"`` in this process, ``"process"`` in
    ``num_workers`` worker processes; default sync: on a 2-core machine the pipe round trip per
    step cost more than the parallel physics saved, see ``benchmarks/env_throughput.py``) and
    ``strip_skybox`` (default: whenever nothing is rendered) and ``fast_obs`` (default True).
    """

    def __init__(self, env_id: str, num_envs: int = 1, seed=None, **options):
        for key in options:
            if key not in _OPTIONS:
                raise EvosafeError(f"{env_id}: unknown option {key!r}; valid options: {', '.join(sorted(_OPTIONS))}")
        sg = import_safety_gymnasium()
        if env_id not in safety_gym_ids():
            raise EvosafeError(f"unknown Safety-Gymnasium id {env_id!r}; e.g. SafetyPointGoal1-v0, SafetyDoggoGoal1-v0")
        render_mode = options.get("render_mode")
        if render_mode not in (None, "rgb_array"):
            raise EvosafeError(f"{env_id}: render_mode must be None or 'rgb_array', got {render_mode!r}")
        backend = options.get("vector_backend", "sync")
        if backend not in ("sync", "process"):
            raise EvosafeError(f"{env_id}: vector_backend must be 'sync' or 'process', got {backend!r}")
        workers = int(options.get("num_workers", min(num_envs, os.cpu_count() or 1)))
        if not 1 <= workers <= num_envs:
            raise EvosafeError(f"{env_id}: num_workers must be between 1 and num_envs={num_envs}, got {workers}")
        strip = bool(options.get("strip_skybox", render_mode is None))
        fast = bool(options.get("fast_obs", True))
        make_kwargs = {k: options[k] for k in ("render_mode", "width", "height", "camera_name") if k in options}
        probe = sg.make(env_id, **make_kwargs)
        obs_space = spaces.Box(probe.observation_space.low.astype(np.float32),
                               probe.observation_space.high.astype(np.float32), dtype=np.float32)
        act_space = spaces.Box(probe.action_space.low.astype(np.float32),
                               probe.action_space.high.astype(np.float32), dtype=np.float32)
        self.max_episode_steps = probe.spec.max_episode_steps if probe.spec else None
        self.env_id = env_id
        super().__init__(num_envs, obs_space, act_space)
        self.backend = backend
        self._seed = seed
        self._started = False
        if backend == "sync":
            self._envs = [probe] + [_make_one(env_id, make_kwargs, strip, fast) for _ in range(num_envs - 1)]
            probe._evosafe_strip = strip
            if fast:
                speed_up_obs(probe)
        else:
            probe.close()
            ctx = mp.get_context("spawn")
            sizes = [num_envs // workers + (w < num_envs % workers) for w in range(workers)]
            self._slices = np.cumsum([0] + sizes)
            self._conns, self._procs = [], []
            for size in sizes:
                parent, child = ctx.Pipe()
                p = ctx.Process(target=_worker, args=(child, env_id, size, make_kwargs, strip, fast), daemon=True)
                p.start()
                child.close()
                self._conns.append(parent)
                self._procs.append(p)
            for c in self._conns:
                self._recv(c)

    @staticmethod
    def _recv(conn):
        status, data = conn.recv()
        if status == "error":
            raise RuntimeError(f"Safety-Gymnasium worker failed:\n{data}")
        return data

    def _seeds(self, seed):
        if seed is None:
            seed = self._seed if not self._started else None
            if seed is None and not self._started:
                seed = int(np.random.SeedSequence().entropy % (1 << 31))
        return [None] * self.num_envs if seed is None else self.expand_seed(seed)

    def reset(self, seed=None):
        """Reset every sub-env; ``seed`` an int (env i gets seed + i) or one int per env."""
        seeds = self._seeds(seed)
        self._started = True
        if self.backend == "sync":
            obs = np.stack([_reset_one(e, s) for e, s in zip(self._envs, seeds)])
        else:
            for c, lo, hi in zip(self._conns, self._slices[:-1], self._slices[1:]):
                c.send(("reset", seeds[lo:hi]))
            obs = np.concatenate([self._recv(c) for c in self._conns])
        self._clear_tallies()
        return obs.astype(np.float32), {}

    def step(self, actions):
        if not self._started:
            raise EvosafeError(f"{self.env_id}: call reset() before step()")
        a = self.check_actions(actions)
        if self.backend == "sync":
            obs, rew, cost, term, trunc, final = _step_many(self._envs, a)
        else:
            for c, lo, hi in zip(self._conns, self._slices[:-1], self._slices[1:]):
                c.send(("step", a[lo:hi]))
            parts = [self._recv(c) for c in self._conns]
            obs, rew, cost, term, trunc, final = (np.concatenate(x) for x in zip(*parts))
        info = self._tally(rew, cost, term | trunc)
        info["final_obs"] = final.astype(np.float32)
        return obs.astype(np.float32), rew, cost, term, trunc, info

    def render(self, index: int = 0) -> np.ndarray:
        if self.backend == "sync":
            return self._envs[index].render()
        w = int(np.searchsorted(self._slices, index, side="right") - 1)
        self._conns[w].send(("render", index - int(self._slices[w])))
        return self._recv(self._conns[w])

    def close(self) -> None:
        if self.backend == "sync":
            for e in self._envs:
                e.close()
            self._envs = []
            return
        for c, p in zip(self._conns, self._procs):
            try:
                c.send(("close", None))
                c.recv()
            except (OSError, EOFError):
                pass
            p.join(timeout=5)
            if p.is_alive():
                p.terminate()
        self._conns, self._procs = [], []
