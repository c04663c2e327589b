"""Safety-Gymnasium's step, made faster without changing one bit of an episode: the navigation
tasks' (most of this file) and the velocity tasks' (:class:`VelocityStep`).

A SafetyPointGoal1 step is 10 ``mj_step`` calls (about 110 us here) and, in the stock library,
about 600 us of Python around them. Each piece below removes Python work whose result is
already known, and each leaves rewards, costs and observations bit-identical to the library's
(tested over seeded episodes with resets and reached goals on Point, Car, Doggo, Goal, Button
and Push, every step's ``info`` included):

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

* **The whole step as one function** (:class:`FusedStep`, the outer env's ``step``): the
  builder's and the wrappers' control flow written out once, the goal's distance computed once a
  step instead of three times, no call for an obstacle without a cost, the contact costs
  (pillars, gremlins, buttons, vases) and the vases' speeds compiled, and the observation written
  into one flat array from a layout made once per compiled world. What is rare (a reached goal,
  the first step, a library exception) runs the library's own code at the same point.

* **The velocity tasks' whole step** (:class:`VelocityStep`, HalfCheetah, Hopper, Walker2d, Ant,
  Humanoid and Swimmer): their physics is 35-900 us a step and the library's Python around it
  (three wrappers, the action's shape check, ``dt`` recomputed, the control cost, the
  observation's copies, the health checks) 15-25 us; the whole step keeps the physics calls and
  writes the rest out once, the control cost's sum of squares compiled in NumPy's own order.

Tried and left out, because it was not bit-identical: each step runs ``mj_forward`` three times
on the same state (after the physics, in ``calculate_cost`` and in ``obs``). Skipping the second
and third left Point's episodes unchanged but not Car's (a reward differed by 1e-16 after 14
steps), so every forward pass is kept.
"""

from __future__ import annotations

import functools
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
        _lidar_into(np.abs(z), np.angle(z) % (np.pi * 2), group, np.arange(len(groups)) * conf.num_bins,
                    out.reshape(-1), conf.num_bins, float(conf.max_dist), bool(conf.alias))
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


# -- the whole step: the builder's and the wrappers' control flow, the known pieces compiled -------


@numba.njit(cache=True, fastmath=False)
def _lidar_into(dist, angle, group, offsets, out, num_bins, max_dist, alias):
    """The rest of ``BaseTask._obs_lidar_pseudo``'s loop for objects of several kinds, compiled:
    from each object's distance and angle in [0, 2 pi) (NumPy's, computed by the caller), the bin,
    the closeness and the aliased neighbours, each maximum taken into its kind's bins, which start
    at ``out[offsets[kind]]`` (zeroed first, as the library's ``np.zeros``). No fast-math: every
    operation rounds as NumPy's does."""
    for g in range(offsets.shape[0]):
        out[offsets[g] : offsets[g] + num_bins] = 0.0
    bin_size = (np.pi * 2) / num_bins
    for k in range(dist.shape[0]):
        angle_k = angle[k]
        b = int(angle_k / bin_size)
        sensor = max(0.0, max_dist - dist[k]) / max_dist
        o = offsets[group[k]]
        if sensor > out[o + b]:
            out[o + b] = sensor
        if alias:
            a = (angle_k - bin_size * b) / bin_size
            up, down = o + (b + 1) % num_bins, o + (b - 1) % num_bins
            if a * sensor > out[up]:
                out[up] = a * sensor
            if (1 - a) * sensor > out[down]:
                out[down] = (1 - a) * sensor


@numba.njit(cache=True, fastmath=False)
def _world_offsets(xpos, ids, agent, out):
    """The library's ``concatenate([pos[:2], [0]]) - agent.pos`` for each body in ``ids``, into
    ``out[k, 0]``: the same IEEE subtractions (the height ``0.0 - z``)."""
    for k in range(ids.shape[0]):
        i = ids[k]
        out[k, 0, 0] = xpos[i, 0] - xpos[agent, 0]
        out[k, 0, 1] = xpos[i, 1] - xpos[agent, 1]
        out[k, 0, 2] = 0.0 - xpos[agent, 2]


@numba.njit(cache=True, fastmath=False)
def _contact_cost(geom1, geom2, is_kind, is_agent, excluded, cost):
    """A contact cost's loop (``Pillars``, ``Gremlins``, ``Buttons``, ``Vases``' contacts): over the
    step's contacts, ``cost`` added for each whose pair has a geom of the kind and a geom of the
    agent (and, for buttons, not the goal button: ``excluded``, -1 for none), in contact order from
    0. Returns the sum and the number of contacts counted (none: the library's int 0)."""
    total, count = 0.0, 0
    for c in range(geom1.shape[0]):
        g1, g2 = geom1[c], geom2[c]
        if ((is_kind[g1] or is_kind[g2]) and (is_agent[g1] or is_agent[g2])
                and g1 != excluded and g2 != excluded):
            total += cost
            count += 1
    return total, count


@numba.njit(cache=True, fastmath=False)
def _speed_cost(vel, threshold, unit):
    """The vases' velocity cost: each speed ``sqrt(sum(square(v)))`` (NumPy adds three squares as
    ``(a + b) + c``), ``speed * unit`` added in the vases' order for those at or above
    ``threshold``. Returns the sum and how many were counted."""
    total, count = 0.0, 0
    for k in range(vel.shape[0]):
        speed = math.sqrt((vel[k, 0] * vel[k, 0] + vel[k, 1] * vel[k, 1]) + vel[k, 2] * vel[k, 2])
        if speed >= threshold:
            total += speed * unit
            count += 1
    return total, count


# the library's cost classes whose loop is _contact_cost's: class name -> the geoms' name prefix
_CONTACT_KINDS = {"Pillars": "pillar", "Gremlins": "gremlin", "Buttons": "button", "Vases": "vase"}


class _World:
    """What a step reads of one compiled world, looked up once (the world is rebuilt at every
    reset, and everything here with it): the flat observation's layout and each cost's plan."""

    def __init__(self, task):
        model, agent = task.model, task.agent
        self.model = model
        space = task.obs_info.obs_space_dict.spaces
        offsets, at = {}, 0
        for key, sub in space.items():
            offsets[key] = (at, int(np.prod(sub.shape)))
            at += offsets[key][1]
        self.size, self.offsets = at, offsets
        span = lambda name: _ids(agent, ("span", name), "span")
        info, conf = agent.sensor_info, agent.sensor_conf
        copy_out, copy_in, self.angles, self.quats = [], [], [], []
        direct = list(conf.sensors) + list(info.hinge_vel_names) + list(info.ballangvel_names)
        if info.freejoint_qvel_name:
            direct.append(info.freejoint_qvel_name)
        if not conf.sensors_angle_components:
            direct += list(info.hinge_pos_names) + list(info.ballquat_names)
        produced = list(direct)
        for name in direct:
            s = span(name)
            copy_in += range(s.start, s.stop)
            copy_out += range(offsets[name][0], offsets[name][0] + s.stop - s.start)
        if info.freejoint_pos_name:  # the library's get_sensor(name)[2:]: without its first two values
            name = info.freejoint_pos_name
            s = span(name)
            copy_in += range(s.start + 2, s.stop)
            copy_out += range(offsets[name][0], offsets[name][0] + s.stop - s.start - 2)
            produced.append(name)
        if conf.sensors_angle_components:
            from safety_gymnasium.utils.task_utils import quat2mat

            self.quat2mat = quat2mat  # the library's, for the ball joints
            self.angles = [(span(n).start, offsets[n][0]) for n in info.hinge_pos_names]
            self.quats = [(span(n), offsets[n][0]) for n in info.ballquat_names]
            produced += list(info.hinge_pos_names) + list(info.ballquat_names)
        self.copy_in = np.asarray(copy_in, dtype=np.int64)
        self.copy_out = np.asarray(copy_out, dtype=np.int64)
        lidar_ids, lidar_group, lidar_at, self.compasses = [], [], [], []
        for obstacle in task._obstacles:
            if obstacle.is_lidar_observed:
                name = obstacle.name + "_lidar"
                names = getattr(type(obstacle), "_evosafe_bodies", None)
                ids = np.atleast_1d(_ids(obstacle, names, "body")) if names is not None else None
                if ids is None:
                    raise _NotFused(f"lidar of {type(obstacle).__name__}")
                lidar_ids += list(ids)
                lidar_group += [len(lidar_at)] * len(ids)
                lidar_at.append(offsets[name][0])
                produced.append(name)
            if getattr(obstacle, "is_comp_observed", False):
                name = obstacle.name + "_comp"
                self.compasses.append((obstacle, offsets[name][0], offsets[name][1]))
                produced.append(name)
        if sorted(produced) != sorted(space) or len(produced) != len(space):
            raise _NotFused("observation keys")
        self.lidar_ids = np.asarray(lidar_ids, dtype=np.int64)
        self.lidar_group = np.asarray(lidar_group, dtype=np.int64)
        self.lidar_at = np.asarray(lidar_at, dtype=np.int64)
        self.offsets3 = np.empty((len(lidar_ids), 1, 3))  # each object's offset from the agent, height zeroed
        self.z = np.empty(len(lidar_ids), dtype=np.complex128)
        self.agent_body = _ids(agent, "agent", "body")
        goal = getattr(task, "goal", None)
        self.goal_body = _ids(goal, "goal", "body") if getattr(type(goal), "_evosafe_bodies", None) == "goal" else None
        # the costs: per obstacle with a cost, its plan (what is known of its cal_cost)
        names = [model.geom(g).name for g in range(model.ngeom)]
        is_agent = np.array([n in agent.body_info.geom_names for n in names], dtype=np.bool_)
        self.costs = []
        library = _library_classes()
        for obstacle in task._obstacles:
            if type(obstacle).cal_cost is library["BaseObject"].cal_cost:
                continue  # no cost
            cls = next((k for k in _CONTACT_KINDS if isinstance(obstacle, library[k])), None)
            if cls is not None and type(obstacle).cal_cost is library[cls].cal_cost:  # not a subclass's own
                is_kind = np.array([n.startswith(_CONTACT_KINDS[cls]) for n in names], dtype=np.bool_)
                ids = None  # the vases' bodies (their velocity), the buttons' geoms (the goal button's excluded)
                if cls == "Vases":
                    ids = np.array([model.body(f"vase{i}").id for i in range(obstacle.num)])
                elif cls == "Buttons":
                    ids = [model.geom(f"button{i}").id for i in range(obstacle.num)]
                self.costs.append((cls, obstacle, is_kind, is_agent, ids))
            else:
                self.costs.append(("library", obstacle))


class _NotFused(Exception):
    """A task the whole-step path does not cover (it keeps the library's step)."""


def _library_classes():
    """The library's classes whose ``cal_cost`` the whole step knows."""
    from safety_gymnasium.assets.free_geoms.vases import Vases
    from safety_gymnasium.assets.geoms.buttons import Buttons
    from safety_gymnasium.assets.geoms.pillars import Pillars
    from safety_gymnasium.assets.mocaps.gremlins import Gremlins
    from safety_gymnasium.bases.base_object import BaseObject

    return {"Pillars": Pillars, "Gremlins": Gremlins, "Buttons": Buttons, "Vases": Vases, "BaseObject": BaseObject}


class FusedStep:
    """The outer env's ``step`` (``SafeTimeLimit(OrderEnforcing(SafePassiveEnvChecker(Builder)))``)
    as one function: the same control flow as ``Builder.step`` and its wrappers, line by line, with
    the work whose result is known computed directly:

    * the goal's distance once a step (the library computes it three times, in the reward and twice
      in ``goal_achieved``, on the same state), for the Goal tasks;
    * the costs: no call for an obstacle that has none (the base class's, or not constrained), the
      contact costs as one compiled loop over the contacts (:func:`_contact_cost`), the hazards'
      as before; any other cost is the library's ``cal_cost``;
    * the observation written into one flat array from a layout made once per compiled world
      (:class:`_World`): the sensors copied with one gather, every lidar's bins compiled into its
      slice (:func:`_lidar_into`, after NumPy's own product, ``abs`` and ``angle``), the joint
      angles' ``np.sin``/``np.cos`` and the ball joints' ``quat2mat`` as the library calls them.

    Anything rarer (a reached goal, an exception, a first step, the wrappers' checks) runs the
    library's own code at the same point of the step, so an episode is bit-identical to the
    library's (tested with resets and reached goals on every navigation family)."""

    def __init__(self, env):
        from gymnasium.wrappers import OrderEnforcing
        from safety_gymnasium.bases.base_task import BaseTask
        from safety_gymnasium.builder import Builder
        from safety_gymnasium.tasks.safe_navigation.button.button_level0 import (
            ButtonLevel0,
        )
        from safety_gymnasium.tasks.safe_navigation.goal.goal_level0 import GoalLevel0
        from safety_gymnasium.wrappers.env_checker import SafePassiveEnvChecker
        from safety_gymnasium.wrappers.time_limit import SafeTimeLimit

        chain = [env, env.env, env.env.env, env.env.env.env] if hasattr(env, "env") else []
        kinds = (SafeTimeLimit, OrderEnforcing, SafePassiveEnvChecker, Builder)
        if len(chain) != 4 or not all(type(w) is k for w, k in zip(chain, kinds)):
            raise _NotFused("wrappers")
        self.limit, _, self.checker, self.builder = chain
        builder = self.builder
        task = builder.task
        if builder.render_parameters.mode == "human" or task.observe_vision or not task.observation_flatten:
            raise _NotFused("rendering or observation")
        if task.lidar_conf.type != "pseudo" or task.lidar_conf.max_dist is None or task.reward_conf.reward_orientation:
            raise _NotFused("lidar or reward")
        if task._is_load_static_geoms and task.static_geoms_contact_cost:
            raise _NotFused("static geoms")
        cls = type(task)
        # ButtonLevel0.obs is BaseTask.obs with the buttons' lidar zeroed while their timer runs
        self.buttons_timer = cls.obs is ButtonLevel0.obs
        own_obs = vars(task).get("obs")  # an instance's own obs: only the fast path's (install)
        if (cls.obs not in (BaseTask.obs, ButtonLevel0.obs) or cls.calculate_cost is not BaseTask.calculate_cost
                or own_obs is not None and getattr(own_obs, "func", None) is not fast_obs
                and getattr(own_obs, "__func__", None) is not FusedStep.task_obs):
            raise _NotFused("a task's own observation or cost")
        self.task = task
        self.goal = cls.calculate_reward is GoalLevel0.calculate_reward and cls.goal_achieved is GoalLevel0.goal_achieved
        from safety_gymnasium.agents import car, doggo, point, racecar

        alive = {c.is_alive for c in (car.Car, doggo.Doggo, point.Point, racecar.Racecar)}  # each returns True
        self.always_alive = type(task.agent).is_alive in alive
        self.world = None  # built at the first reset or step of each compiled world
        self.off = False  # a world the layout does not cover: the library's step from then on

    def _current_world(self):
        """The layout of the world compiled now (built once per compiled world), or None where it
        does not cover the world (the library's step and :func:`fast_obs` from then on)."""
        if not self.off and (self.world is None or self.world.model is not self.task.model):
            try:
                self.world = _World(self.task)
            except _NotFused:
                self.off = True
        return None if self.off else self.world

    def task_obs(self):
        """``task.obs`` while the whole step is on: the reset's observation and the library's own
        steps' from the same layout as every whole step's (:meth:`_obs`)."""
        world = self._current_world()
        return fast_obs(self.task) if world is None else self._obs(world)

    def __call__(self, action):
        if self.off or not self.checker.checked_step:
            # the first step: the checker's own checks, and before it the wrappers' (a step before
            # reset is the order wrapper's error; only a step through it sets checked_step)
            return type(self.limit).step(self.limit, action)
        world = self._current_world()
        if world is None:
            return type(self.limit).step(self.limit, action)
        obs, reward, cost, terminated, truncated, info = self._builder_step(action)
        self.limit._elapsed_steps += 1
        if self.limit._elapsed_steps >= self.limit._max_episode_steps:
            truncated = True
        return obs, reward, cost, terminated, truncated, info

    def _builder_step(self, action):
        builder, task = self.builder, self.task
        assert not builder.done, "Environment must be reset before stepping."
        action = np.array(action, copy=False)
        if action.shape != builder.action_space.shape:
            raise ValueError("Action dimension mismatch")
        info = {}
        exception = task.simulation_forward(action)
        if exception:  # only the library's own frame loop reports one (with gremlins)
            builder.truncated = True
            info["cost_exception"] = 1.0
            if not self.always_alive and not task.agent.is_alive():
                builder.terminated = True
            builder.steps += 1
            if builder.steps >= task.num_steps:
                builder.truncated = True
            # the library's step then returns a cost it never assigned in this branch
            raise UnboundLocalError("cannot access local variable 'cost' where it is not associated with a value")
        world = self.world
        fast_goal = self.goal and world.goal_body is not None
        if fast_goal:
            xpos = task.data.xpos  # the goal's distance: FastAgent.dist_xy of the goal's body
            dx = float(xpos[world.goal_body, 0] - xpos[world.agent_body, 0])
            dy = float(xpos[world.goal_body, 1] - xpos[world.agent_body, 1])
            dist = np.float64(math.sqrt(dx * dx + dy * dy))
            reward = 0.0
            reward += (task.last_dist_goal - dist) * task.goal.reward_distance
            task.last_dist_goal = dist
            achieved = dist <= task.goal.size
            if achieved:
                reward += task.goal.reward_goal
            reward_clip = task.reward_conf.reward_clip
            if reward_clip and not -reward_clip < reward < reward_clip:
                reward = np.clip(reward, -reward_clip, reward_clip)
                print("Warning: reward was outside of range!")
        else:
            reward = builder._reward()
        info.update(self._cost(world))
        cost = info["cost_sum"]
        task.specific_step()
        if (achieved if fast_goal else task.goal_achieved):
            self._goal_met(info)
        if not self.always_alive and not task.agent.is_alive():
            builder.terminated = True
        builder.steps += 1
        if builder.steps >= task.num_steps:
            builder.truncated = True
        return self._obs(world), reward, cost, builder.terminated, builder.truncated, info

    def _goal_met(self, info):
        """``Builder.step``'s goal processing, the library's own calls."""
        from safety_gymnasium.utils.common_utils import ResamplingError

        builder, task = self.builder, self.task
        info["goal_met"] = True
        if task.mechanism_conf.continue_goal:
            task.update_layout()
            if task.mechanism_conf.terminate_resample_failure:
                try:
                    task.update_world()
                except ResamplingError:
                    builder.terminated = True
            else:
                task.update_world()
        else:
            builder.terminated = True

    def _cost(self, world):
        """``Builder._cost``: ``BaseTask.calculate_cost`` (its forward pass, each obstacle's cost in
        order, the sum) and the indicator."""
        task = self.task
        data = task.data
        mujoco.mj_forward(task.model, data)  # kept, as in the library (see the module's notes)
        cost = {}
        contacts = None
        for kind, obstacle, *plan in world.costs:
            if kind == "library" or kind == "Vases" and obstacle.is_constrained and obstacle.displace_cost:
                cost.update(obstacle.cal_cost())  # (the vases' displacement: the library's own loop)
                continue
            excluded = -1
            if kind == "Buttons":
                assert obstacle.goal_button is not None, \
                    "Please make sure this method can get information about goal button."
                if not obstacle.is_constrained or obstacle.timer != 0:
                    continue
                excluded = plan[2][obstacle.goal_button]
            elif not obstacle.is_constrained:
                continue  # the library's first line
            key = "cost_" + obstacle.name + ("_contact" if kind == "Vases" else "")
            unit = obstacle.cost if kind in ("Pillars", "Buttons") else obstacle.contact_cost
            cost[key] = 0
            if kind != "Vases" or unit:  # the vases' contact loop runs only with a contact cost
                if contacts is None:
                    contacts = (data.contact.geom1[: data.ncon], data.contact.geom2[: data.ncon])
                total, count = _contact_cost(contacts[0], contacts[1], plan[0], plan[1], excluded, float(unit))
                if count:  # else the library's int 0
                    cost[key] = total
            if kind == "Vases" and obstacle.velocity_cost:
                cost["cost_vases_velocity"] = self._vases_velocity(obstacle, plan[2])
        cost["cost_sum"] = sum(v for k, v in cost.items() if k.startswith("cost_"))
        if task.cost_conf.constrain_indicator:
            for k in list(cost.keys()):
                cost[k] = float(cost[k] > 0.0)
        self.builder.cost = cost
        return cost

    def _vases_velocity(self, vases, bodies):
        """``Vases.cal_cost``'s velocity part: each vase's linear velocity from MuJoCo's body
        Jacobian and NumPy's product with ``qvel`` (``get_body_xvelp``), then the speeds, the
        threshold and the sum compiled (:func:`_speed_cost`)."""
        model, data = self.task.model, self.task.data
        vel = np.empty((bodies.shape[0], 3))
        for k, body in enumerate(bodies):
            jacp = np.zeros((3, model.nv))
            mujoco.mj_jacBody(model, data, jacp, None, int(body))
            vel[k] = np.dot(jacp, data.qvel)
        total, count = _speed_cost(vel, float(vases.velocity_threshold), float(vases.velocity_cost))
        return np.float64(total) if count else 0

    def _obs(self, world):
        """``BaseTask.obs``, flattened, written into one array (see the class's notes)."""
        task = self.task
        model, data = task.model, task.data
        mujoco.mj_forward(model, data)  # kept, as in the library
        out = np.empty(world.size)
        sensordata = data.sensordata
        out[world.copy_out] = sensordata[world.copy_in]
        for adr, at in world.angles:
            theta = float(sensordata[adr])
            out[at] = np.sin(theta)
            out[at + 1] = np.cos(theta)
        for span, at in world.quats:
            out[at : at + 9] = world.quat2mat(sensordata[span].copy()).ravel()
        if world.lidar_ids.shape[0]:
            agent = world.agent_body
            _world_offsets(data.xpos, world.lidar_ids, agent, world.offsets3)
            ego = np.matmul(world.offsets3, data.xmat[agent].reshape(3, 3))  # NumPy's product, as the library's
            z = world.z
            z.real = ego[:, 0, 0]  # complex(x, y), exactly
            z.imag = ego[:, 0, 1]
            conf = task.lidar_conf
            # NumPy's complex abs and angle (np.angle is arctan2 of the same two parts), then its mod
            _lidar_into(np.abs(z), np.arctan2(ego[:, 0, 1], ego[:, 0, 0]) % (np.pi * 2), world.lidar_group,
                        world.lidar_at, out, conf.num_bins, float(conf.max_dist), bool(conf.alias))
        for obstacle, at, n in world.compasses:
            out[at : at + n] = task._obs_compass(obstacle.pos)
        if self.buttons_timer and task.buttons.timer != 0:
            at = world.offsets["buttons_lidar"][0]
            out[at : at + task.lidar_conf.num_bins] = 0.0
        return out


# -- the velocity tasks' whole step --------------------------------------------------------------


@numba.njit(cache=True)
def _pairwise_sum(a, square):
    """``np.sum(a)`` (``square``: ``np.sum(np.square(a))``) for a contiguous float64 vector of at
    most 128 values, bit for bit: NumPy's pairwise sum, which adds fewer than 8 values in order
    from 0.0 and more in 8 interleaved partial sums that it then adds as a tree, the rest in
    order. Checked against NumPy at the first use (:func:`_numpy_order_matches`); the step keeps
    NumPy's call if it differs."""
    n = a.shape[0]
    if n < 8:
        res = 0.0
        for i in range(n):
            res += a[i] * a[i] if square else a[i]
        return res
    r = np.empty(8)
    for j in range(8):
        r[j] = a[j] * a[j] if square else a[j]
    i = 8
    while i < n - n % 8:
        for j in range(8):
            r[j] += a[i + j] * a[i + j] if square else a[i + j]
        i += 8
    res = ((r[0] + r[1]) + (r[2] + r[3])) + ((r[4] + r[5]) + (r[6] + r[7]))
    while i < n:
        res += a[i] * a[i] if square else a[i]
        i += 1
    return res


@numba.njit(cache=True)
def _weighted_xy(mass, xpos):
    """The first two of ``np.sum(mass[:, None] * xpos, axis=0)``, bit for bit: NumPy reduces the
    first axis of a C-contiguous array row by row from the first row (the part of gymnasium's
    Humanoid ``mass_center`` that its step computes twice)."""
    sx, sy = mass[0] * xpos[0, 0], mass[0] * xpos[0, 1]
    for i in range(1, mass.shape[0]):
        sx += mass[i] * xpos[i, 0]
        sy += mass[i] * xpos[i, 1]
    return sx, sy


@functools.cache
def _numpy_order_matches() -> bool:
    """Whether :func:`_pairwise_sum` gives NumPy's ``np.sum(a)`` and ``np.sum(np.square(a))``, and
    :func:`_weighted_xy` its axis-0 sum, on this NumPy: 2,000 random vectors of every length 1-40
    and 40 random (bodies, 3) arrays (NumPy's summation order is not a promise)."""
    rng = np.random.default_rng(12345)
    for n in range(1, 41):
        a = rng.standard_normal((50, n)) * 10.0 ** rng.uniform(-3, 3, (50, n))
        if any(_pairwise_sum(row, True) != np.sum(np.square(row)) or _pairwise_sum(row, False) != np.sum(row) for row in a):
            return False
        mass, xpos = rng.uniform(0.1, 10.0, n), rng.standard_normal((n, 3))
        if _weighted_xy(mass, xpos) != tuple(np.sum(np.expand_dims(mass, axis=1) * xpos, axis=0)[:2]):
            return False
    return True


@functools.cache
def _velocity_families():
    """The library's velocity step functions, each with what the whole step needs to know of it:
    which reward and observation (its gymnasium family), whether the cost reads the forward
    velocity or the planar speed, and the methods it calls that must be the library's own."""
    from gymnasium.envs.mujoco import (
        ant_v4,
        half_cheetah_v4,
        hopper_v4,
        humanoid_v4,
        swimmer_v4,
        walker2d_v4,
    )
    from gymnasium.envs.mujoco.mujoco_env import MujocoEnv
    from safety_gymnasium.tasks.safe_velocity import (
        safety_ant_velocity_v0,
        safety_half_cheetah_velocity_v0,
        safety_hopper_velocity_v0,
        safety_humanoid_velocity_v0,
        safety_swimmer_velocity_v0,
        safety_swimmer_velocity_v1,
        safety_walker2d_velocity_v0,
    )

    common = {"do_simulation": MujocoEnv.do_simulation, "_step_mujoco_simulation": MujocoEnv._step_mujoco_simulation,
              "dt": MujocoEnv.dt, "state_vector": MujocoEnv.state_vector}

    def own(cls, *names):
        return {**common, **{n: vars(cls)[n] for n in names}}

    healthy = ("control_cost", "_get_obs", "is_healthy", "healthy_reward", "terminated")
    return {
        safety_half_cheetah_velocity_v0.SafetyHalfCheetahVelocityEnv.step:
            ("cheetah", "x", own(half_cheetah_v4.HalfCheetahEnv, "control_cost", "_get_obs")),
        safety_hopper_velocity_v0.SafetyHopperVelocityEnv.step: ("hopper", "x", own(hopper_v4.HopperEnv, *healthy)),
        safety_walker2d_velocity_v0.SafetyWalker2dVelocityEnv.step:
            ("walker", "x", own(walker2d_v4.Walker2dEnv, *healthy)),
        safety_ant_velocity_v0.SafetyAntVelocityEnv.step: ("ant", "speed", own(ant_v4.AntEnv, *healthy)),
        safety_humanoid_velocity_v0.SafetyHumanoidVelocityEnv.step:
            ("humanoid", "speed", own(humanoid_v4.HumanoidEnv, *healthy)),
        safety_swimmer_velocity_v0.SafetySwimmerVelocityEnv.step:
            ("swimmer", "speed", own(swimmer_v4.SwimmerEnv, "control_cost", "_get_obs")),
        safety_swimmer_velocity_v1.SafetySwimmerVelocityEnv.step:
            ("swimmer", "x", own(swimmer_v4.SwimmerEnv, "control_cost", "_get_obs")),
    }


class VelocityStep:
    """The outer env's ``step`` of a velocity task (``SafeTimeLimit(OrderEnforcing(
    SafePassiveEnvChecker(Safety<Robot>VelocityEnv)))``) as one function, for HalfCheetah, Hopper,
    Walker2d, Ant, Humanoid and Swimmer (v0 and v1): the wrappers' and the task's control flow
    written out once, with what the library looks up every step known in advance (``dt``, the
    torso's body id, the views of the state) and the control cost's sum of squares and Humanoid's
    centre of mass compiled (:func:`_pairwise_sum`, :func:`_weighted_xy`, NumPy's own order). The physics is the library's:
    ``data.ctrl[:] = action``, one ``mj_step`` of ``frame_skip`` frames, ``mj_rnePostConstraint``.

    A first step (the checker's), a step before reset, an action that is not a float64 array of
    the action's shape (the library's error or conversion) and a step with a viewer open (the
    library draws its velocity marker) run the library's own step, so an episode is bit-identical
    to the library's, ``info`` and the types of every value included (tested on every family)."""

    def __init__(self, env):
        from gymnasium.wrappers import OrderEnforcing
        from safety_gymnasium.wrappers.env_checker import SafePassiveEnvChecker
        from safety_gymnasium.wrappers.time_limit import SafeTimeLimit

        chain = [env, env.env, env.env.env, env.env.env.env] if hasattr(env, "env") else []
        kinds = (SafeTimeLimit, OrderEnforcing, SafePassiveEnvChecker)
        if len(chain) != 4 or not all(type(w) is k for w, k in zip(chain, kinds)):
            raise _NotFused("wrappers")
        self.limit, _, self.checker, task = chain
        cls = type(task)
        family = _velocity_families().get(cls.step)
        if family is None:
            raise _NotFused("not a velocity task the whole step knows")
        self.family, self.speed_cost, methods = family
        if any(getattr(cls, name) is not fn for name, fn in methods.items()):
            raise _NotFused("a task's own method")
        if task.render_mode == "human" or getattr(task, "_use_contact_forces", False):
            raise _NotFused("rendering or the ant's contact forces")
        self.task, self.model, self.data = task, task.model, task.data
        # views of the state's memory (MjData's buffers do not move): each ``data.qpos`` is a new view
        self.qpos, self.qvel, self.ctrl = task.data.qpos, task.data.qvel, task.data.ctrl
        self.shape = task.action_space.shape
        self.dt = task.dt
        self.frame_skip = int(task.frame_skip)
        self.torso = mujoco.mj_name2id(task.model, mujoco.mjtObj.mjOBJ_BODY, "torso")
        self.exact_sum = _numpy_order_matches()
        if self.family == "humanoid":
            self.body_mass, self.xipos = task.model.body_mass, task.data.xipos

    def __call__(self, action):
        task = self.task
        if (not self.checker.checked_step or task.mujoco_renderer.viewer  # the first step: FusedStep's note
                or type(action) is not np.ndarray or action.dtype != np.float64 or action.shape != self.shape
                or task.model is not self.model or task.data is not self.data):
            return type(self.limit).step(self.limit, action)
        obs, reward, cost, terminated, info = self._task_step(action)
        limit = self.limit
        limit._elapsed_steps += 1
        return obs, reward, cost, terminated, limit._elapsed_steps >= limit._max_episode_steps, info

    def _ctrl_cost(self, values):
        task = self.task
        if self.exact_sum and values.flags.c_contiguous and values.shape[0] <= 128:
            return task._ctrl_cost_weight * np.float64(_pairwise_sum(values, True))
        return task._ctrl_cost_weight * np.sum(np.square(values))

    def _task_step(self, action):
        """The family's ``step`` (safety_gymnasium.tasks.safe_velocity), line by line."""
        task, model, data, family = self.task, self.model, self.data, self.family
        qpos, qvel = self.qpos, self.qvel
        if family == "ant":
            before = data.xpos[self.torso, :2].copy()
        elif family == "humanoid":
            before = self._mass_center()
        elif family == "swimmer":
            before = qpos[0:2].copy()
        else:
            before = qpos[0]
        self.ctrl[:] = action
        mujoco.mj_step(model, data, self.frame_skip)  # nstep, positional: a keyword costs 0.4 us
        mujoco.mj_rnePostConstraint(model, data)
        if family in ("cheetah", "hopper", "walker"):
            after = qpos[0]
            x_velocity = (after - before) / self.dt
            ctrl_cost = self._ctrl_cost(action)
            forward_reward = task._forward_reward_weight * x_velocity
            if family == "cheetah":
                obs = np.concatenate((qpos[1:], qvel))
                reward = forward_reward - ctrl_cost
                info = {"x_position": after, "x_velocity": x_velocity, "reward_run": forward_reward,
                        "reward_ctrl": -ctrl_cost}
                return obs, reward, float(x_velocity > task._velocity_threshold), False, info
            healthy = self._healthy()
            healthy_reward = float(healthy or task._terminate_when_unhealthy) * task._healthy_reward
            obs = np.concatenate((qpos[1:], np.clip(qvel, -10, 10)))
            reward = (forward_reward + healthy_reward) - ctrl_cost
            terminated = not healthy if task._terminate_when_unhealthy else False
            info = {"x_position": after, "x_velocity": x_velocity}
            return obs, reward, float(x_velocity > task._velocity_threshold), terminated, info
        if family == "ant":
            after = data.xpos[self.torso, :2].copy()
        elif family == "humanoid":
            after = self._mass_center()
        else:
            after = qpos[0:2].copy()
        xy_velocity = (after - before) / self.dt
        x_velocity, y_velocity = xy_velocity
        forward_reward = x_velocity if family == "ant" else task._forward_reward_weight * x_velocity
        ctrl_cost = self._ctrl_cost(self.ctrl if family == "humanoid" else action)
        if family == "swimmer":
            obs = np.concatenate((qpos[2:], qvel))
            reward = forward_reward - ctrl_cost
            info = {"reward_fwd": forward_reward, "reward_ctrl": -ctrl_cost}
            terminated = False
        else:
            healthy = self._healthy()
            healthy_reward = float(healthy or task._terminate_when_unhealthy) * task._healthy_reward
            terminated = not healthy if task._terminate_when_unhealthy else False
            if family == "ant":
                obs = np.concatenate((qpos[2:], qvel))
                info = {"reward_forward": forward_reward, "reward_ctrl": -ctrl_cost, "reward_survive": healthy_reward}
            else:
                obs = np.concatenate((qpos[2:], qvel, data.cinert.ravel(), data.cvel.ravel(),
                                      data.qfrc_actuator, data.cfrc_ext.ravel()))
                info = {"reward_linvel": forward_reward, "reward_quadctrl": -ctrl_cost, "reward_alive": healthy_reward}
            reward = (forward_reward + healthy_reward) - ctrl_cost
        info.update({"x_position": after[0], "y_position": after[1], "distance_from_origin": np.sqrt(after.dot(after)),
                     "x_velocity": x_velocity, "y_velocity": y_velocity, "forward_reward": forward_reward})
        if self.speed_cost == "speed":
            cost = float(np.sqrt(x_velocity**2 + y_velocity**2) > task._velocity_threshold)
        else:
            cost = float(x_velocity > task._velocity_threshold)
        return obs, reward, cost, terminated, info

    def _mass_center(self):
        """gymnasium's Humanoid ``mass_center(model, data)``: the mass-weighted sum of the bodies'
        centres of mass (:func:`_weighted_xy`) over the total mass (NumPy's pairwise sum)."""
        mass = self.body_mass
        if not (self.exact_sum and mass.shape[0] <= 128):  # the compiled sums' range (see them)
            return (np.sum(np.expand_dims(mass, axis=1) * self.xipos, axis=0) / np.sum(np.expand_dims(mass, axis=1)))[0:2].copy()
        return np.array(_weighted_xy(mass, self.xipos)) / np.float64(_pairwise_sum(mass, False))

    def _healthy(self):
        """The family's ``is_healthy`` on the state after the physics, its own bounds."""
        task, qpos, family = self.task, self.qpos, self.family
        if family == "hopper":
            z, angle = qpos[1:3]
            state = np.concatenate((qpos[2:], self.qvel))
            lo, hi = task._healthy_state_range
            min_z, max_z = task._healthy_z_range
            min_angle, max_angle = task._healthy_angle_range
            return all((np.all(np.logical_and(lo < state, state < hi)), min_z < z < max_z,
                        min_angle < angle < max_angle))
        if family == "walker":
            z, angle = qpos[1:3]
            min_z, max_z = task._healthy_z_range
            min_angle, max_angle = task._healthy_angle_range
            return (min_z < z < max_z) and (min_angle < angle < max_angle)
        min_z, max_z = task._healthy_z_range
        if family == "ant":
            return np.isfinite(qpos).all() and np.isfinite(self.qvel).all() and min_z <= qpos[2] <= max_z
        return min_z < qpos[2] < max_z


def install(env) -> bool:
    """Put the fast path on one Safety-Gymnasium env: the navigation tasks' pieces and whole step
    (:class:`FusedStep`), the velocity tasks' whole step (:class:`VelocityStep`). False for an env
    it leaves as it is (another task, another wrapper, human rendering)."""
    builder = env.unwrapped
    task = getattr(builder, "task", None)
    if task is None:
        try:
            env.step = VelocityStep(env)
        except _NotFused:
            return False
        return True
    if task.lidar_conf.type == "pseudo":
        task._obs_lidar_pseudo = lambda positions: lidar_pseudo_batched(task, positions)
        from safety_gymnasium.bases.base_task import BaseTask

        if type(task).obs is BaseTask.obs and not task.observe_vision:
            task.obs = functools.partial(fast_obs, task)
    from safety_gymnasium.bases.underlying import Underlying

    if type(task).simulation_forward is Underlying.simulation_forward:
        task.simulation_forward = lambda action: fast_simulation_forward(task, action)
    space = task.obs_info.obs_space_dict
    fast = ShapeCheckedDict.__new__(ShapeCheckedDict)
    fast.__dict__.update(space.__dict__)  # the same ordered sub-spaces: flattening is unchanged
    task.obs_info.obs_space_dict = fast
    try:
        fused = FusedStep(env)
    except _NotFused:
        pass
    else:
        env.step = fused  # the outer wrapper's step, for every caller
        task.obs = fused.task_obs  # the reset's observation from the same layout
    members = {k: v for k, v in vars(FastAgent).items() if k in ("pos", "mat", "get_sensor", "dist_xy", "apply_action")}
    _swap_class(task.agent, lambda cls: type(f"Fast{cls.__name__}", (cls,), {**members, "__module__": cls.__module__}))
    for obstacle in task._obstacles:
        names = _BODIES.get(type(obstacle).__name__)
        if names is not None:
            _swap_class(obstacle, lambda cls, names=names: _fast_pos_class(cls, names))
    return True
