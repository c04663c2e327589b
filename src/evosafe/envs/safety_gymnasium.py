"""Safety-Gymnasium tasks (``SafetyDoggoGoal1-v0`` and every other id) behind evosafe's batched API.

What lives here, each solved from inside evosafe without touching site-packages:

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
3. **Missing textures.** safety-gymnasium 1.0.0 names PNG files it does not ship (the Race
   tasks' floor, the meshes' textures), so no Race world compiles, the stock library's included;
   :func:`strip_missing_textures` removes those textures (drawn, never simulated) before MuJoCo
   compiles the world.
4. **The fast path** (:mod:`evosafe.envs.sg_speed`, option ``fast_obs``, default on): the
   navigation tasks' step without name look-ups and with their observation computed in batches,
   the velocity tasks' step without the library's Python around the physics, each as one
   function; episodes stay bit-identical to the library's.
5. **The vector adapter.** :class:`SafetyGymVecEnv` steps its sub-environments in this process
   (``vector_backend="sync"``) or in worker processes (``"process"``), with automatic reset and
   the final observation kept for bootstrapping.
"""

from __future__ import annotations

import contextvars
import copy
import dataclasses
import multiprocessing as mp
import os
import re
import traceback
import warnings

import numpy as np
from gymnasium import spaces

from ..errors import EvosafeError
from . import sg_speed
from .base import VecEnv, mujoco_bytes, parse_cost_names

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


_TEXTURE = re.compile(r"<texture\b[^>]*?\bfile=\"([^\"]+)\"[^>]*?(?:/>|>\s*</texture>)")
_TEXTURE_DIR = re.compile(r"\btexturedir=\"([^\"]*)\"")
_NAME = re.compile(r"\bname=\"([^\"]*)\"")


def strip_missing_textures(xml: str) -> str:
    """The world XML without the 2D textures whose image file does not exist, and without the
    materials' references to them.

    safety-gymnasium 1.0.0 names eight PNG files it does not ship (``village_floor.PNG``, the
    Race tasks' floor, and the textures of its meshes: bushes, walls, cliffs, a door), so MuJoCo
    refuses to compile every Race world, the stock library's included. A texture is only ever
    drawn: it sets no mass, size, friction or contact parameter, and a material without one falls
    back to its colour. The meshes themselves (the collision geometry) are shipped and kept.
    """
    found = _TEXTURE_DIR.search(xml)
    base = found.group(1) if found else ""
    gone = []

    def drop(m):
        if m.group(1) and os.path.isfile(os.path.join(base, m.group(1))):
            return m.group(0)
        name = _NAME.search(m.group(0))
        gone.append(name.group(1) if name else "")
        return ""

    xml = _TEXTURE.sub(drop, xml)
    for name in filter(None, gone):
        xml = re.sub(rf"(<material\b[^>]*?)\s+texture=\"{re.escape(name)}\"", r"\1", xml)
    return xml


class _MjModelProxy:
    def __init__(self, real):
        self._real = real

    def from_xml_string(self, xml, *args, **kwargs):
        if _strip_skybox.get():
            xml = strip_skybox(xml)
        return self._real.from_xml_string(strip_missing_textures(xml), *args, **kwargs)

    def __getattr__(self, name):
        return getattr(self._real, name)


class _MujocoProxy:
    """Stands for ``mujoco`` inside ``safety_gymnasium.world``; only MjModel.from_xml_string differs."""

    def __init__(self, real):
        self._real = real
        self.MjModel = _MjModelProxy(real.MjModel)

    def __getattr__(self, name):
        return getattr(self._real, name)


class _CachedYaml:
    """Stands for ``yaml`` inside ``safety_gymnasium.world``, which parses the same assets file on
    every reset (about 18 ms of a 40 ms reset): the file is parsed once, and each load returns a
    deep copy of that parse, so the world builder may change it as before."""

    def __init__(self, real):
        self._real = real
        self._parsed = {}

    def load(self, stream, Loader):  # noqa: N803 - yaml's own argument name
        name = getattr(stream, "name", None)
        if name is None:
            return self._real.load(stream, Loader=Loader)
        key = (name, os.stat(name).st_mtime_ns, Loader)
        if key not in self._parsed:
            self._parsed[key] = self._real.load(stream, Loader=Loader)
        return copy.deepcopy(self._parsed[key])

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
    if not isinstance(world.yaml, _CachedYaml):
        world.yaml = _CachedYaml(world.yaml)
    _module = safety_gymnasium
    return _module


def safety_gym_ids() -> list[str]:
    import_safety_gymnasium()
    from safety_gymnasium.utils.registration import safe_registry

    return sorted(k for k in safe_registry if k.startswith("Safety"))


def unsupported_reason(env_id: str) -> str | None:
    """Why evosafe refuses a registered Safety-Gymnasium id, or None when it trains on it.

    Two families are refused, read from the id's registered config (not guessed from its name),
    and so are their ``...Gymnasium-v*`` conversions, which safety-gymnasium registers with
    Gymnasium beside them:

    * **Vision** (``observe_vision``): the observation is a Dict holding a 256 x 256 x 3 RGB
      camera image under ``vision``, rendered with OpenGL at every step. evosafe's policies are
      MLPs over a vector; flattening 196,608 pixels into one would train, slowly and badly, on
      an input no study in this field uses. The id without ``Vision`` is the same task with
      vector observations (lidar, joint sensors).
    * **Debug** (``debug``): the robot is driven from the keyboard of a human-rendered window
      and the step ignores the action it is given, so nothing could be learnt.
    """
    import_safety_gymnasium()
    import gymnasium

    spec = gymnasium.registry.get(env_id)  # safety-gymnasium registers its ids there too
    config = (spec.kwargs or {}).get("config", {}) if spec is not None else {}
    base = (spec.kwargs or {}).get("task_id", env_id) if spec is not None else env_id
    if config.get("observe_vision"):
        return (f"{env_id} observes a 256x256x3 RGB camera image (the observation key 'vision'), and evosafe's "
                f"policies are MLPs over a vector observation; {base} is the same task with vector observations")
    if config.get("debug"):
        return (f"{env_id} takes its actions from the keyboard of a rendered window and ignores the policy's; "
                f"train on {base}, the same task")
    return None


# -- 4. the vector adapter ---------------------------------------------------------------------


def _refusing_library_errors(env_id, what, fn):
    """``fn()``, with a failure inside Safety-Gymnasium or MuJoCo (a missing asset, a model that
    does not compile) turned into one line naming the id: the user learns it before anything is
    written, not as a traceback."""
    try:
        return fn()
    except EvosafeError:
        raise
    except Exception as e:  # noqa: BLE001 - any library failure here means the id cannot be used
        lines = [line for line in str(e).splitlines() if line.strip()]
        if len(lines) > 1 and lines[0].startswith("Safety-Gymnasium worker failed"):
            lines = lines[-1:]  # a worker's traceback: its last line is the error
        reason = " ".join(" ".join(lines).split()) or type(e).__name__
        raise EvosafeError(f"{env_id}: Safety-Gymnasium failed to {what} it: {type(e).__name__}: {reason}") from None

_OPTIONS = {"render_mode", "width", "height", "camera_name", "vector_backend", "num_workers", "strip_skybox",
            "fast_obs", "costs"}


def _make_one(env_id, make_kwargs, strip, fast_obs):
    sg = import_safety_gymnasium()
    env = sg.make(env_id, **make_kwargs)
    env._evosafe_strip = strip
    if fast_obs:
        sg_speed.install(env)
    return env


def _reset_one(env, seed):
    token = _strip_skybox.set(env._evosafe_strip)
    try:
        return env.reset(seed=seed)[0]
    finally:
        _strip_skybox.reset(token)


def _step_many(envs, actions, parts=None):
    """Step each env once, resetting those whose episode ended; the per-env loop of MuJoCo tasks.
    ``parts`` (several constraints): per constraint, the ``info`` keys of the library's cost parts
    it sums; the step's cost is then their total and a 7th value holds them ``(n, k)``."""
    n = len(envs)
    if parts is not None:
        costs = np.zeros((n, len(parts)))
        out = _step_many_parts(envs, actions, parts, costs)
        return (*out, costs)
    if n == 1:  # one env: no per-env lists and stacks
        obs, r, c, te, tr, _ = envs[0].step(actions[0])
        final = obs[None]
        if te or tr:
            obs = _reset_one(envs[0], None)
        return obs[None], np.array([r], float), np.array([c], float), np.array([te]), np.array([tr]), final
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


def _step_many_parts(envs, actions, parts, costs):
    out_obs, out_final = [], []
    n = len(envs)
    rew = np.zeros(n)
    term, trunc = np.zeros(n, bool), np.zeros(n, bool)
    for i, (env, a) in enumerate(zip(envs, actions)):
        obs, rew[i], _, term[i], trunc[i], info = env.step(a)
        for j, keys in enumerate(parts):
            costs[i, j] = sum(float(info.get(key, 0.0)) for key in keys)
        out_final.append(obs)
        if term[i] or trunc[i]:
            obs = _reset_one(env, None)
        out_obs.append(obs)
    return np.stack(out_obs), rew, costs.sum(axis=1), term, trunc, np.stack(out_final)


def cost_parts(env_id: str, make_kwargs: dict, strip: bool) -> dict:
    """The separate costs a Safety-Gymnasium task computes, name -> the ``info`` keys they sum:
    one per cost part of the library (``info["cost_hazards"]`` is ``hazards``, and so on), and
    ``vases`` for the three parts of the vases (contact, displacement, velocity) together. Read
    off a copy of the task built and reset for it (the parts exist once the world is built)."""
    state = np.random.get_state()  # building a task draws from NumPy's global generator
    env = _make_one(env_id, make_kwargs, strip, False)
    try:
        _refusing_library_errors(env_id, "reset", lambda: _reset_one(env, 0))
        keys = [k for k in env.unwrapped.task.calculate_cost() if k.startswith("cost_") and k != "cost_sum"]
    finally:
        env.close()
        np.random.set_state(state)
    parts = {k[len("cost_"):]: [k] for k in keys}
    vases = [k for k in keys if k.startswith("cost_vases_")]
    if vases:
        parts["vases"] = vases
    return parts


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
                result = _step_many(envs, *data)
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


_MUJOCO_BYTES: dict = {}  # (env id, skybox stripped, render mode) -> bytes of one copy's MuJoCo buffers


class SafetyGymVecEnv(VecEnv):
    """``num_envs`` copies of a Safety-Gymnasium task stepped as one batch.

    Options: ``render_mode`` (None or ``"rgb_array"``), ``width``/``height``/``camera_name`` of
    rendered frames, ``vector_backend`` (``"sync"`` in this process, ``"process"`` in
    ``num_workers`` worker processes; default sync: on a 2-core machine the pipe round trip per
    step cost more than the parallel physics saved, see ``benchmarks/env_throughput.py``) and
    ``strip_skybox`` (default: whenever nothing is rendered) and ``fast_obs`` (default True: the
    bit-identical fast path of :mod:`~evosafe.envs.sg_speed`; False runs the library's own code).
    """

    def __init__(self, env_id: str, num_envs: int = 1, seed=None, **options):
        for key in options:
            if key not in _OPTIONS:
                raise EvosafeError(f"{env_id}: unknown option {key!r}; valid options: {', '.join(sorted(_OPTIONS))}")
        sg = import_safety_gymnasium()
        if env_id not in safety_gym_ids():
            raise EvosafeError(f"unknown Safety-Gymnasium id {env_id!r}; e.g. SafetyPointGoal1-v0, SafetyDoggoGoal1-v0")
        reason = unsupported_reason(env_id)
        if reason:
            raise EvosafeError(f"not supported: {reason}")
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
        probe = _refusing_library_errors(env_id, "build", lambda: sg.make(env_id, **make_kwargs))
        if not isinstance(probe.observation_space, spaces.Box):
            probe.close()
            raise EvosafeError(f"not supported: {env_id} has a {type(probe.observation_space).__name__} observation "
                               f"space ({probe.observation_space}); evosafe's policies need a vector (a flat Box)")
        obs_space = spaces.Box(probe.observation_space.low.astype(np.float32),
                               probe.observation_space.high.astype(np.float32), dtype=np.float32)
        act_space = spaces.Box(probe.action_space.low.astype(np.float32),
                               probe.action_space.high.astype(np.float32), dtype=np.float32)
        self.max_episode_steps = probe.spec.max_episode_steps if probe.spec else None
        self.env_id = env_id
        super().__init__(num_envs, obs_space, act_space)
        self.backend = backend
        self._parts = None  # several constraints: per constraint, the library's info keys it sums
        if options.get("costs") is not None:
            try:
                available = cost_parts(env_id, make_kwargs, strip)
            except BaseException:
                probe.close()
                raise
            if not available:
                probe.close()
                raise EvosafeError(f"{env_id}: this task computes no separate costs to choose from (option costs)")
            names = parse_cost_names(options["costs"], list(available), env_id)
            self.set_cost_names(names)
            self._parts = [available[n] for n in names]
        self._seed = seed
        self._started = False
        self._strip, self._make_kwargs = strip, make_kwargs
        self._single = backend == "sync" and num_envs == 1 and self._parts is None  # _step_single
        if backend == "sync":
            self._envs = [probe] + [_make_one(env_id, make_kwargs, strip, fast) for _ in range(num_envs - 1)]
            probe._evosafe_strip = strip
            if fast:
                sg_speed.install(probe)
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
        first = not self._started
        self._started = True

        def reset_all():
            if self.backend == "sync":
                return np.stack([_reset_one(e, s) for e, s in zip(self._envs, seeds)])
            for c, lo, hi in zip(self._conns, self._slices[:-1], self._slices[1:]):
                c.send(("reset", seeds[lo:hi]))
            return np.concatenate([self._recv(c) for c in self._conns])

        # the first reset compiles the first world: a failure there is the id's, said in one line
        obs = _refusing_library_errors(self.env_id, "reset", reset_all) if first else reset_all()
        self._clear_tallies()
        return obs.astype(np.float32), {}

    def step(self, actions):
        if not self._started:
            raise EvosafeError(f"{self.env_id}: call reset() before step()")
        a = self.check_actions(actions)
        if self._single:
            return self._step_single(a)
        costs = None
        if self.backend == "sync":
            out = _step_many(self._envs, a, self._parts)
        else:
            for c, lo, hi in zip(self._conns, self._slices[:-1], self._slices[1:]):
                c.send(("step", (a[lo:hi], self._parts)))
            parts = [self._recv(c) for c in self._conns]
            out = tuple(np.concatenate(x) for x in zip(*parts))
        obs, rew, cost, term, trunc, final = out[:6]
        if self._parts is not None:
            costs = out[6]
        info = self._tally(rew, cost, term | trunc, costs)
        info["final_obs"] = final.astype(np.float32)
        return obs.astype(np.float32), rew, cost, term, trunc, info

    def _step_single(self, a):
        """:meth:`step` for one in-process env and one cost (a run at OmniSafe's settings): the
        same values as the general path, without its per-env lists, stacks and array tallies."""
        env = self._envs[0]
        obs, r, c, te, tr, _ = env.step(a[0])
        final = obs.astype(np.float32)[None]
        done = bool(te or tr)
        if done:
            obs = _reset_one(env, None)
        info = self._tally_single(r, c, done)
        info["final_obs"] = final
        values, flags = np.array((r, c), float), np.array((te, tr), bool)  # each pair's rows: views of one
        return obs.astype(np.float32)[None], values[0:1], values[1:2], flags[0:1], flags[1:2], info

    def bytes_per_env(self) -> int:
        """The base class's count and the MuJoCo buffers of one copy of the task, measured on a
        copy built and reset for it (the world is compiled at the first reset), once per process."""
        key = (self.env_id, self._strip, self._make_kwargs.get("render_mode"))
        if key not in _MUJOCO_BYTES:
            state = np.random.get_state()  # building a task draws from NumPy's global generator
            env = _make_one(self.env_id, self._make_kwargs, self._strip, False)
            try:
                _refusing_library_errors(self.env_id, "reset", lambda: _reset_one(env, 0))
                _MUJOCO_BYTES[key] = mujoco_bytes(env)
            finally:
                env.close()
                np.random.set_state(state)
        return super().bytes_per_env() + _MUJOCO_BYTES[key]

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
