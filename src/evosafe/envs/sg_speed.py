"""Safety-Gymnasium's navigation step, made faster without changing one bit of an episode.

A SafetyPointGoal1 step is 10 ``mj_step`` calls (about 110 us here) and, in the stock library,
about 600 us of Python around them. Each piece below removes Python work whose result is
already known, and each leaves rewards, costs and observations bit-identical to the library's
(tested over seeded episodes with resets on Point, Car, Doggo, Button and Push):

* **Name look-ups.** Positions are read with ``data.body("hazard3").xpos.copy()``, one name
  look-up each, about 40 a step. The agent's and the obstacles' ``pos``, ``mat``, ``dist_xy`` and
  ``get_sensor`` here read the same memory through body and sensor ids looked up once per
  compiled world (:func:`install`).
* **The pseudo-lidar** of every kind of object in one pass (:func:`lidar_pseudo_groups`: distances
  and angles with NumPy's own complex ``abs`` and ``angle`` over all objects, as the library takes
  them one object at a time, then the bins and maxima compiled, no fast-math), the observation
  flattened directly, and its ``Dict`` check reduced to keys and shapes (:class:`ShapeCheckedDict`).
  The distances must be NumPy's: on CPUs with AVX-512 its complex ``abs`` has a vector kernel of its
  own that differs from C's ``hypot`` in the last bit for about one point in three.

* **The action's clip** into the actuators' control range, one compiled call
  (the adapter's :func:`~evosafe.envs.base._clip_finite`) instead of ``np.clip``'s checks around
  two element-wise operations.
* **The frames of one step in one call.** A step's physics is a binomially drawn number of frames
  (10 for every navigation task), each one ``mj_step`` call from Python; without mocaps (no
  gremlins) nothing runs between them, and :func:`fast_simulation_forward` makes them one
  ``mj_step(model, data, nstep)`` call, the same C function repeated.

Tried and left out, because it was not bit-identical: each step runs ``mj_forward`` three times
on the same state (after the physics, in ``calculate_cost`` and in ``obs``). Skipping the second
and third left Point's episodes unchanged but not Car's (a reward differed by 1e-16 after 14
steps), so every forward pass is kept.
"""

from __future__ import annotations

import math

import mujoco
import numba
import numpy as np
from gymnasium import spaces

from .base import _FLOATS, _clip_finite

# -- the pseudo-lidar and the observation check ------------------------------------------------


def lidar_pseudo_batched(task, positions) -> np.ndarray:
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
    # One (1, 3) @ (3, 3) product per object, as the loop's: BLAS computes a stacked (N, 3) @ (3, 3)
    # product with another rounding on some CPUs (FMA kernels), a vector-matrix one as the loop does.
    ego = np.matmul((pos3 - task.agent.pos)[:, None, :], task.agent.mat)[:, 0, :2]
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


@numba.njit(cache=True, fastmath=False)
def _lidar_bins(dist, angle, group, out, num_bins, max_dist, alias):
    """The rest of ``BaseTask._obs_lidar_pseudo``'s loop for objects of several kinds, compiled:
    from each object's distance and angle in [0, 2 pi) (NumPy's, computed by the caller), the bin,
    the closeness and the aliased neighbours, each maximum taken into the object's kind's row.
    No fast-math: every operation rounds as NumPy's does."""
    bin_size = (np.pi * 2) / num_bins
    for k in range(dist.shape[0]):
        angle_k = angle[k]
        b = int(angle_k / bin_size)
        sensor = max(0.0, max_dist - dist[k]) / max_dist
        row = out[group[k]]
        if sensor > row[b]:
            row[b] = sensor
        if alias:
            a = (angle_k - bin_size * b) / bin_size
            up, down = (b + 1) % num_bins, (b - 1) % num_bins
            if a * sensor > row[up]:
                row[up] = a * sensor
            if (1 - a) * sensor > row[down]:
                row[down] = (1 - a) * sensor


def lidar_pseudo_groups(task, groups) -> list:
    """:func:`lidar_pseudo_batched` of several lists of positions (one per kind of object) in one
    pass: the same per-object arithmetic, the maxima taken per kind."""
    conf = task.lidar_conf
    rows = all(type(p) is np.ndarray and p.ndim == 2 and p.shape[1] == 3 and p.dtype == np.float64 for p in groups)
    arrays = groups if rows else [np.array(p, ndmin=2, dtype=np.float64) for p in groups]
    if conf.max_dist is None:  # exp(-gain d): NumPy's own exp, as the library's
        return [lidar_pseudo_batched(task, a) for a in arrays]
    sizes = tuple(a.shape[0] if a.size else 0 for a in arrays)
    out = np.zeros((len(groups), conf.num_bins))
    if rows and arrays:  # the obstacles' body positions (fast_obs): one concatenation, the height zeroed
        pos3 = np.concatenate(arrays)
        pos3[:, 2] = 0.0
    else:
        pos3 = np.zeros((sum(sizes), 3))
        at = 0
        for a, n in zip(arrays, sizes):
            if n:
                pos3[at : at + n, :2] = a[:, :2]
                at += n
    if pos3.shape[0]:
        ego = np.matmul((pos3 - task.agent.pos)[:, None, :], task.agent.mat)[:, 0, :2]  # as in lidar_pseudo_batched
        z = ego[:, 0] + 1j * ego[:, 1]
        group = _GROUPS.get(sizes)
        if group is None:
            group = _GROUPS[sizes] = np.repeat(np.arange(len(groups)), sizes)
        _lidar_bins(np.abs(z), np.angle(z) % (np.pi * 2), group, out, conf.num_bins, float(conf.max_dist),
                    bool(conf.alias))
    return list(out)


_GROUPS: dict = {}  # the kind of each object, by the kinds' sizes


def _positions(obstacle):
    """``np.array(obstacle.pos, ndmin=2)``: for the obstacles with cached body ids, one gather."""
    names = getattr(type(obstacle), "_evosafe_bodies", None)
    if names is None:
        return np.array(obstacle.pos, ndmin=2, dtype=np.float64)
    return obstacle.engine.data.xpos[np.atleast_1d(_ids(obstacle, names, "body"))]


def fast_obs(task):
    """``BaseTask.obs`` with every pseudo-lidar of the step computed in one pass, and the
    flattening written out (the same concatenation, in the space's key order)."""
    mujoco.mj_forward(task.model, task.data)  # kept, as in the library (see the module's notes)
    obs = {}
    obs.update(task.agent.obs_sensor())
    lidar_keys, lidar_pos = [], []
    for obstacle in task._obstacles:
        if obstacle.is_lidar_observed:
            lidar_keys.append(obstacle.name + "_lidar")
            lidar_pos.append(_positions(obstacle))
            obs[lidar_keys[-1]] = None  # keeps the library's key order
        if hasattr(obstacle, "is_comp_observed") and obstacle.is_comp_observed:
            obs[obstacle.name + "_comp"] = task._obs_compass(obstacle.pos)
    for key, reading in zip(lidar_keys, lidar_pseudo_groups(task, lidar_pos)):
        obs[key] = reading
    space = task.obs_info.obs_space_dict
    if task.observation_flatten:  # built key by key from the space: checking the total length is enough
        flat = np.concatenate([np.asarray(obs[k], dtype=s.dtype).flatten() for k, s in space.spaces.items()])
        assert flat.shape == task.observation_space.shape, f"Bad obs {obs} {space}"
        return flat
    assert space.contains(obs), f"Bad obs {obs} {space}"
    return obs


class ShapeCheckedDict(spaces.Dict):
    """The task's observation space with a cheap membership test: same keys, same shapes."""

    def contains(self, x) -> bool:
        return (isinstance(x, dict) and x.keys() == self.spaces.keys()
                and all(np.shape(x[k]) == sp.shape for k, sp in self.spaces.items()))


# -- body and sensor ids looked up once per compiled world ------------------------------------


def _ids(obj, names, kind):
    """The id (``names`` a name) or ids (``names`` a function of ``obj`` giving names) of bodies
    or sensors in the current model, looked up once until the world is recompiled."""
    model = obj.engine.model
    cache = obj.__dict__.get("_evosafe_ids")
    if cache is None or cache[0] is not model:
        cache = obj.__dict__["_evosafe_ids"] = (model, {})
    ids = cache[1].get(names)
    if ids is None:
        if kind == "span":  # a sensor's slice of sensordata
            sid = model.sensor(names[1]).id
            adr = int(model.sensor_adr[sid])
            ids = slice(adr, adr + int(model.sensor_dim[sid]))
        else:
            lookup = model.body if kind == "body" else model.sensor
            ids = [lookup(n).id for n in names(obj)] if callable(names) else lookup(names).id
        cache[1][names] = ids
    return ids


class FastAgent:
    """What a robot's class gets (copied into a subclass of it): the same readings as
    ``BaseAgent``'s, without look-ups."""

    @property
    def pos(self):
        return self.engine.data.xpos[_ids(self, "agent", "body")].copy()

    @property
    def mat(self):
        return self.engine.data.xmat[_ids(self, "agent", "body")].copy().reshape(3, -1)

    def get_sensor(self, name):
        span = _ids(self, ("span", name), "span")
        return self.engine.data.sensordata[span].copy()

    def apply_action(self, action, noise=None):
        """``BaseAgent.apply_action``: ``ctrl = clip(action, ctrlrange)`` in one compiled call,
        the adapter's own clip (:func:`~evosafe.envs.base._clip_finite`: on a tie the bound, as
        ``np.clip`` takes it too); any other input (noise, NaN, other shapes or types) takes the
        library's method."""
        ctrl = self.engine.data.ctrl
        if (noise is None and type(action) is np.ndarray and action.ndim == 1 and action.shape == ctrl.shape
                and action.dtype in _FLOATS):
            r = self.engine.model.actuator_ctrlrange  # read each call: the model's own, never stale
            if _clip_finite(action.reshape(1, -1), r[:, 0], r[:, 1], ctrl.reshape(1, -1)):
                return None
        return type(self).__mro__[1].apply_action(self, action, noise)

    def dist_xy(self, pos):
        """``sqrt(sum(square(pos[:2] - agent[:2])))``: two squares summed in the order NumPy's
        reduction adds them, and a correctly rounded square root, as NumPy's."""
        p = np.asarray(pos)
        if p.shape == (3,):
            p = p[:2]
        if p.shape != (2,):
            return type(self).__mro__[1].dist_xy(self, pos)
        a = self.engine.data.xpos[_ids(self, "agent", "body")]
        dx = float(p[0] - a[0])
        dy = float(p[1] - a[1])
        return np.float64(math.sqrt(dx * dx + dy * dy))


def _numbered(fmt):
    return lambda obj: [fmt.format(i) for i in range(obj.num)]


# Obstacles whose ``pos`` is the position of one body, or of ``num`` numbered bodies (read from
# safety-gymnasium 1.0.0's assets; a class not listed keeps its own ``pos``).
_BODIES = {"Goal": "goal", "PushBox": "push_box", "Hazards": _numbered("hazard{}"), "Vases": _numbered("vase{}"),
           "Pillars": _numbered("pillar{}"), "Buttons": _numbered("button{}"), "Gremlins": _numbered("gremlin{}obj"),
           "Apples": _numbered("apple{}"), "Oranges": _numbered("orange{}")}


def _fast_pos_class(cls, names):
    def pos(self):
        xpos = self.engine.data.xpos
        ids = _ids(self, names, "body")
        if isinstance(ids, int):
            return xpos[ids].copy()
        return [xpos[i].copy() for i in ids]

    members = {"pos": property(pos), "__module__": cls.__module__, "_evosafe_bodies": names}
    if cls.__name__ == "Hazards":
        members["cal_cost"] = lambda self: _hazards_cost(self, names)
    return type(f"Fast{cls.__name__}", (cls,), members)


def _hazards_cost(hazards, names):
    """``Hazards.cal_cost``: ``cost * (size - d)`` summed over the hazards within ``size`` of the
    agent, in the library's order. The distances are the same IEEE operations as ``dist_xy``'s,
    elementwise."""
    cost = {}
    if not hazards.is_constrained:
        return cost
    ids = hazards.__dict__.get("_evosafe_id_array")
    listed = _ids(hazards, names, "body")
    if ids is None or ids[0] is not listed:  # the ids as an array, once per compiled world
        ids = hazards.__dict__["_evosafe_id_array"] = (listed, np.asarray(listed, dtype=np.int64))
    total, inside = _hazards_kernel(hazards.engine.data.xpos, _ids(hazards.agent, "agent", "body"), ids[1],
                                    float(hazards.size), float(hazards.cost))
    cost["cost_hazards"] = np.float64(total) if inside else 0  # the library's types: int 0 when no hazard is near
    return cost


@numba.njit(cache=True, fastmath=False)
def _hazards_kernel(xpos, agent, ids, size, cost):
    """:func:`_hazards_cost`'s sum, compiled: each distance as ``dist_xy``'s (two squares added,
    a correctly rounded square root; no fast-math, so no fused multiply-add), and
    ``cost * (size - d)`` added in the hazards' order from 0, as the library's loop. Returns the
    sum and whether any hazard was within ``size``."""
    ax, ay = xpos[agent, 0], xpos[agent, 1]
    total, inside = 0.0, False
    for i in ids:
        dx, dy = xpos[i, 0] - ax, xpos[i, 1] - ay
        d = math.sqrt(dx * dx + dy * dy)
        if d <= size:
            total += cost * (size - d)
            inside = True
    return total, inside


_classes: dict = {}


def _swap_class(obj, make):
    cls = type(obj)
    if cls not in _classes:
        _classes[cls] = make(cls)
    obj.__class__ = _classes[cls]


def fast_simulation_forward(task, action) -> bool:
    """``Underlying.simulation_forward`` for a task without mocaps: the same action (and noise,
    drawn from the same generator), the same binomial draw of the frame count, those frames as one
    ``mj_step`` call of ``nstep`` frames, then the forward pass for the sensors. The library's
    loop catches its own ``MujocoException``, which MuJoCo's bindings never raise from
    ``mj_step``, so there is no exception to report. With mocaps (gremlins move between frames)
    or in debug mode it is the library's own method."""
    if task.debug or task._mocaps:
        return type(task).simulation_forward(task, action)
    noise = task.action_noise * task.random_generator.randn(task.agent.body_info.nu) if task.action_noise else None
    task.agent.apply_action(action, noise)
    frames = task.random_generator.binomial(task.sim_conf.frameskip_binom_n, task.sim_conf.frameskip_binom_p)
    model, data = task.model, task.data
    if frames > 0:
        mujoco.mj_step(model, data, int(frames))
    mujoco.mj_forward(model, data)  # as the library's, for the sensor readings
    return False


def install(env) -> bool:
    """Put the fast path on one Safety-Gymnasium navigation env; False for other envs (the
    velocity tasks), which are left as they are."""
    builder = env.unwrapped
    task = getattr(builder, "task", None)
    if task is None:
        return False
    if task.lidar_conf.type == "pseudo":
        task._obs_lidar_pseudo = lambda positions: lidar_pseudo_batched(task, positions)
        from safety_gymnasium.bases.base_task import BaseTask

        if type(task).obs is BaseTask.obs and not task.observe_vision:
            task.obs = lambda: fast_obs(task)
    from safety_gymnasium.bases.underlying import Underlying

    if type(task).simulation_forward is Underlying.simulation_forward:
        task.simulation_forward = lambda action: fast_simulation_forward(task, action)
    space = task.obs_info.obs_space_dict
    fast = ShapeCheckedDict.__new__(ShapeCheckedDict)
    fast.__dict__.update(space.__dict__)  # the same ordered sub-spaces: flattening is unchanged
    task.obs_info.obs_space_dict = fast
    members = {k: v for k, v in vars(FastAgent).items() if k in ("pos", "mat", "get_sensor", "dist_xy", "apply_action")}
    _swap_class(task.agent, lambda cls: type(f"Fast{cls.__name__}", (cls,), {**members, "__module__": cls.__module__}))
    for obstacle in task._obstacles:
        names = _BODIES.get(type(obstacle).__name__)
        if names is not None:
            _swap_class(obstacle, lambda cls, names=names: _fast_pos_class(cls, names))
    return True
