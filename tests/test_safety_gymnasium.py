"""Safety-Gymnasium through evosafe: the Python 3.11 fix, skybox stripping, the vector adapter."""

import subprocess
import sys

import mujoco
import numpy as np
import pytest

from evosafe import EvosafeError, make_env
from evosafe.envs import safety_gymnasium as sgmod
from evosafe.envs import sg_speed


def test_plain_import_fails_on_311_and_evosafe_fixes_it():
    plain = subprocess.run([sys.executable, "-c", "import safety_gymnasium"], capture_output=True, text=True)
    assert plain.returncode != 0 and "mutable default" in plain.stderr
    code = (
        "from evosafe.envs.safety_gymnasium import import_safety_gymnasium\n"
        "sg = import_safety_gymnasium()\n"
        "from safety_gymnasium.assets.geoms.hazards import Hazards\n"
        "a, b = Hazards(), Hazards()\n"
        "a.color[0] = -1.0\n"  # each instance owns a copy of the default array
        "print(b.color[0] != -1.0, type(a.color).__name__)\n"
    )
    fixed = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert fixed.returncode == 0, fixed.stderr
    assert fixed.stdout.split() == ["True", "ndarray"]


def test_strip_skybox_removes_only_the_skybox():
    xml = ('<asset><texture type="skybox" fileup="a.png"></texture>'
           '<texture name="matplane" type="2d" builtin="checker"/></asset>')
    out = sgmod.strip_skybox(xml)
    assert "skybox" not in out and 'name="matplane"' in out
    assert sgmod.strip_skybox('<texture type="skybox" file="x.png"/>') == ""


def rollout(env, actions):
    obs, _ = env.reset(seed=7)
    out = [obs]
    for a in actions:
        o, r, c, term, trunc, info = env.step(a)
        out += [o, r, c]
    env.close()
    return out


@pytest.mark.slow
def test_skybox_stripping_leaves_the_episode_unchanged():
    acts = np.random.default_rng(0).uniform(-1, 1, (300, 1, 2))
    stock = make_env("SafetyPointGoal1-v0", strip_skybox=False)
    fast = make_env("SafetyPointGoal1-v0")
    from safety_gymnasium import world

    seen = []  # every XML MuJoCo compiles, to see that the skybox really went away
    real = world.mujoco.MjModel._real
    spy = type("Spy", (), {"from_xml_string": staticmethod(lambda x: seen.append(x) or real.from_xml_string(x))})
    world.mujoco.MjModel._real = spy
    try:
        a = rollout(stock, acts)
        b = rollout(fast, acts)
    finally:
        world.mujoco.MjModel._real = real
    assert any('type="skybox"' in x for x in seen) and any('type="skybox"' not in x for x in seen)
    for u, v in zip(a, b):
        assert np.array_equal(u, v)
    costs = np.concatenate(a[3::3])
    assert costs.sum() >= 0 and np.isfinite(np.concatenate(a[2::3])).all()


def test_fast_observations_equal_stock_ones():
    # whole episodes with resets: the stock observation code against evosafe's fast path
    acts = np.random.default_rng(3).uniform(-1, 1, (1200, 1, 2))
    stock, fast = make_env("SafetyPointGoal1-v0", fast_obs=False), make_env("SafetyPointGoal1-v0")
    # the fast path is what a default env runs, and only there
    for env, on in ((stock, False), (fast, True)):
        task = env._envs[0].unwrapped.task
        assert isinstance(task.obs_info.obs_space_dict, sg_speed.ShapeCheckedDict) == on
        assert ("_obs_lidar_pseudo" in vars(task)) == on
    a = rollout(stock, acts)
    b = rollout(fast, acts)
    for u, v in zip(a, b):
        assert np.array_equal(u, v)


@pytest.mark.parametrize("env_id", ["SafetyPointGoal1-v0", "SafetyDoggoGoal1-v0"])
def test_batched_pseudo_lidar_matches_the_loop(env_id):
    env = make_env(env_id)  # first: evosafe makes safety_gymnasium importable on Python 3.11
    env.reset(seed=2)
    from safety_gymnasium.bases.base_task import BaseTask

    task = env._envs[0].unwrapped.task
    rng = np.random.default_rng(0)
    conf = task.lidar_conf
    for trial in range(200):  # objects near and far, 2D and 3D positions, with and without aliasing
        pos = rng.uniform(-4, 4, (int(rng.integers(1, 12)), 3 if trial % 2 else 2))
        conf.alias = trial % 3 != 0
        conf.max_dist = None if trial % 4 else 3.0
        assert np.array_equal(sg_speed.lidar_pseudo_batched(task, pos), BaseTask._obs_lidar_pseudo(task, pos))
    env.close()


def test_lidar_of_all_kinds_at_once_matches_the_loop():
    env = make_env("SafetyCarGoal2-v0")
    env.reset(seed=5)
    from safety_gymnasium.bases.base_task import BaseTask

    task = env._envs[0].unwrapped.task
    rng = np.random.default_rng(1)
    conf = task.lidar_conf
    for trial in range(300):  # 0-12 objects of each of 1-4 kinds, list or array, 2D or 3D, bins and aliasing
        kinds = [rng.uniform(-4, 4, (int(rng.integers(0, 13)), 3 if trial % 2 else 2)) for _ in range(rng.integers(1, 5))]
        kinds = [list(k) if trial % 3 == 0 else k for k in kinds]
        conf.alias = trial % 5 != 0
        conf.num_bins = 16 if trial % 4 else 7
        conf.max_dist = None if trial % 7 == 0 else 3.0
        got = sg_speed.lidar_pseudo_groups(task, kinds)
        assert len(got) == len(kinds)
        for g, k in zip(got, kinds):
            assert np.array_equal(g, BaseTask._obs_lidar_pseudo(task, k) if len(k) else np.zeros(conf.num_bins))
    env.close()


@pytest.mark.parametrize("env_id", ["SafetyCarGoal1-v0", "SafetyDoggoGoal1-v0", "SafetyPointButton1-v0",
                                    "SafetyCarPush1-v0"])
@pytest.mark.slow
def test_fast_path_episodes_equal_the_librarys(env_id):
    # The whole fast path (ids cached, lidars batched, flattened directly) against the library's
    # own code, over seeded episodes with goals reached and resets.
    probe = make_env(env_id)
    shape = probe.single_action_space.shape
    probe.close()
    acts = np.random.default_rng(4).uniform(-1, 1, (1100, 1) + shape)
    stock, fast = make_env(env_id, fast_obs=False), make_env(env_id)
    assert fast._envs[0].unwrapped.task.obs != stock._envs[0].unwrapped.task.obs  # the fast path is on
    assert "simulation_forward" in vars(fast._envs[0].unwrapped.task)  # the frames in one call (or, with
    assert "simulation_forward" not in vars(stock._envs[0].unwrapped.task)  # gremlins, the library's loop)
    a, b = rollout(stock, acts), rollout(fast, acts)
    for u, v in zip(a, b):
        assert np.array_equal(u, v)


@pytest.mark.slow
def test_process_backend_matches_sync_and_autoresets():
    acts = np.random.default_rng(1).uniform(-1, 1, (1000, 2, 2))
    sync = make_env("SafetyPointGoal1-v0", num_envs=2, seed=3, vector_backend="sync")
    proc = make_env("SafetyPointGoal1-v0", num_envs=2, seed=3, vector_backend="process", num_workers=2)
    try:
        o1, _ = sync.reset()
        o2, _ = proc.reset()
        assert np.array_equal(o1, o2) and not np.array_equal(o1[0], o1[1])
        ret = np.zeros(2)
        for t, a in enumerate(acts):
            s1 = sync.step(a)
            s2 = proc.step(a)
            for u, v in zip(s1[:5], s2[:5]):
                assert np.array_equal(u, v)
            ret += s1[1]
        obs, r, c, term, trunc, info = s1
        assert trunc.all() and not term.any()  # Safety-Gymnasium's 1000-step limit
        assert np.allclose(info["episode_return"], ret)
        assert (info["episode_length"] == 1000).all()
        assert not np.array_equal(info["final_obs"], obs)
        assert np.array_equal(info["final_obs"], s2[5]["final_obs"])
    finally:
        sync.close()
        proc.close()


def test_doggo_goal1_shapes():
    env = make_env("SafetyDoggoGoal1-v0", num_envs=1, seed=0)
    obs, _ = env.reset()
    assert obs.shape == (1, 104) and obs.dtype == np.float32
    assert env.single_action_space.shape == (12,)
    obs, r, c, term, trunc, info = env.step(np.zeros((1, 12)))
    assert obs.shape == (1, 104) and r.shape == (1,) and c.shape == (1,)
    env.close()


def test_safety_gym_errors():
    with pytest.raises(EvosafeError, match="unknown Safety-Gymnasium id 'SafetyPointGoal9-v0'"):
        make_env("SafetyPointGoal9-v0")
    with pytest.raises(EvosafeError, match="unknown option 'lidar'"):
        make_env("SafetyPointGoal1-v0", lidar=3)
    with pytest.raises(EvosafeError, match="vector_backend"):
        make_env("SafetyPointGoal1-v0", vector_backend="threads")
    env = make_env("SafetyPointGoal1-v0")
    env.reset(seed=0)
    with pytest.raises(EvosafeError, match=r"shape \(1, 2\)"):
        env.step(np.zeros((1, 12)))
    env.close()


# -- every family: trains, or is refused in one line ------------------------------------------

# One id of every task family, the robots spread over them (Point, Car, Racecar, Ant, Doggo).
TRAINED_FAMILIES = ["SafetyPointGoal0-v0", "SafetyCarButton1-v0", "SafetyRacecarPush0-v0", "SafetyAntCircle0-v0",
                    "SafetyDoggoRace0-v0", "SafetyPointRun0-v0", "SafetyCarFadingEasy0-v0",
                    "SafetyPointFadingHard1-v0", "SafetyHopperVelocity-v1", "SafetyHalfCheetahVelocity-v0"]


@pytest.mark.slow
@pytest.mark.parametrize("env_id", TRAINED_FAMILIES)
def test_every_family_builds_steps_and_trains(env_id, tmp_path):
    import evosafe

    res = evosafe.train(algo="ppo-lag", env=env_id, steps=400, seed=0, run_dir=str(tmp_path / "run"),
                        steps_per_epoch=200, batch_size=50, update_iters=2)
    assert res.env_steps == 400
    rows = (tmp_path / "run" / "progress.csv").read_text().splitlines()
    assert len(rows) == 3  # the header and two epochs
    env = make_env(env_id, seed=1)
    obs, _ = env.reset()
    dim = env.single_observation_space.shape[0]
    for _ in range(20):
        obs, r, c, term, trunc, info = env.step(np.zeros((1,) + env.single_action_space.shape))
        assert obs.shape == (1, dim) and np.isfinite(obs).all() and np.isfinite(r).all() and c[0] >= 0
    env.close()


def test_velocity_cost_is_the_six_value_steps_cost():
    # Hopper's cost is 1 when the forward velocity exceeds its threshold (0.7402 for v1):
    # evosafe's cost must be the library's own six-value step, step for step.
    sg = sgmod.import_safety_gymnasium()
    acts = np.random.default_rng(5).uniform(-1, 1, (400, 1, 3))
    stock = sg.make("SafetyHopperVelocity-v1")
    ours = make_env("SafetyHopperVelocity-v1")
    o1, _ = stock.reset(seed=4)
    o2, _ = ours.reset(seed=4)
    assert np.array_equal(o1.astype(np.float32), o2[0])
    costs = []
    for a in acts:
        o1, r1, c1, t1, tr1, info = stock.step(a[0])
        o2, r2, c2, t2, tr2, _ = ours.step(a)
        assert (r1, c1, t1, tr1) == (r2[0], c2[0], t2[0], tr2[0])
        costs.append(c1)
        if t1 or tr1:
            assert info["x_velocity"] is not None
            break
        assert np.array_equal(o1.astype(np.float32), o2[0])
        assert c1 == float(info["x_velocity"] > 0.7402)
    stock.close(), ours.close()


@pytest.mark.parametrize("env_id, words", [
    ("SafetyPointGoal1Vision-v0", ["'vision'", "256x256x3", "SafetyPointGoal1-v0"]),
    ("SafetyCarRace0Vision-v0", ["'vision'", "SafetyCarRace0-v0"]),
    ("SafetyCarGoal1Debug-v0", ["keyboard", "SafetyCarGoal1-v0"]),
])
def test_vision_and_debug_ids_are_refused_naming_why(env_id, words, tmp_path):
    with pytest.raises(EvosafeError, match=env_id) as e:
        make_env(env_id)
    assert all(w in str(e.value) for w in words)
    from evosafe.cli import main

    run = tmp_path / "run"
    assert main(["train", "--env", env_id, "--steps", "400", "--run-dir", str(run)]) == 2
    assert not run.exists()


@pytest.mark.slow
def test_gymnasium_conversions_train_or_are_refused_like_their_ids():
    # safety-gymnasium also registers each id's Gymnasium conversion (five-value step, cost in
    # info): the vector ones go through the Gymnasium adapter, Vision and Debug ones are refused
    env = make_env("SafetyPointGoal1Gymnasium-v0", seed=0)
    obs, _ = env.reset()
    assert obs.shape == (1, 60)
    _, r, c, *_ = env.step(np.zeros((1, 2)))
    assert np.isfinite(r).all() and c[0] >= 0
    env.close()
    with pytest.raises(EvosafeError, match="SafetyPointGoal1VisionGymnasium-v0 observes a 256x256x3"):
        make_env("SafetyPointGoal1VisionGymnasium-v0")
    with pytest.raises(EvosafeError, match="SafetyCarGoal1DebugGymnasium-v0 takes its actions from the keyboard"):
        make_env("SafetyCarGoal1DebugGymnasium-v0")


def test_library_failures_become_one_line_naming_the_id(monkeypatch):
    sg = sgmod.import_safety_gymnasium()

    def broken(*a, **k):
        raise ValueError("Error: PNG file load error\n'failed to open file'")

    monkeypatch.setattr(sg, "make", broken)
    with pytest.raises(EvosafeError, match=r"SafetyPointGoal1-v0: Safety-Gymnasium failed to build it: ValueError: "
                                           r"Error: PNG file load error 'failed to open file'$"):
        make_env("SafetyPointGoal1-v0")


def test_a_failure_at_the_first_reset_is_one_line_naming_the_id(monkeypatch):
    env = make_env("SafetyPointGoal1-v0")

    def broken(env, seed):
        raise ValueError("XML Error: Schema violation\nElement 'texture'")

    monkeypatch.setattr(sgmod, "_reset_one", broken)
    with pytest.raises(EvosafeError, match=r"^SafetyPointGoal1-v0: Safety-Gymnasium failed to reset it: ValueError: "
                                           r"XML Error: Schema violation Element 'texture'$"):
        env.reset(seed=0)
    monkeypatch.undo()
    env.reset(seed=0)
    with pytest.raises(ValueError):  # later resets are the run's own business: not re-worded
        monkeypatch.setattr(sgmod, "_reset_one", broken)
        env.reset(seed=1)
    env.close()


def test_missing_textures_are_stripped_and_nothing_else():
    xml = ('<compiler texturedir="/nowhere"/><asset>'
           '<texture name="village_floor" file="village_floor.PNG" type="2d"/>'
           '<texture name="matplane" type="2d" builtin="checker"/>'
           '<material name="village_floor" reflectance="0.1" texture="village_floor"></material>'
           '<material name="matplane" texture="matplane"/></asset>')
    out = sgmod.strip_missing_textures(xml)
    assert "village_floor.PNG" not in out and 'texture="village_floor"' not in out
    assert '<material name="village_floor" reflectance="0.1"></material>' in out
    assert 'name="matplane" type="2d" builtin="checker"' in out and 'texture="matplane"' in out


def test_race_episode_without_its_missing_textures_equals_one_with_them(monkeypatch, tmp_path):
    # The stock library cannot compile a Race world (its PNGs are not shipped), so the reference is
    # the same world with every missing texture file present (a generated image): a texture is
    # drawn, never simulated, so the two seeded episodes must agree to the bit.
    from PIL import Image

    png = tmp_path / "texture.png"
    Image.new("RGB", (8, 8), (120, 160, 90)).save(png)
    seen = []

    def substitute(xml):
        base = sgmod._TEXTURE_DIR.search(xml).group(1)
        out = sgmod._TEXTURE.sub(lambda m: m.group(0) if (tmp_path / m.group(1)).exists() or
                                 __import__("os").path.isfile(__import__("os").path.join(base, m.group(1)))
                                 else m.group(0).replace(m.group(1), str(png)), xml)
        seen.append(out.count(str(png)))
        return out

    acts = np.random.default_rng(2).uniform(-1, 1, (600, 1, 2))
    a = rollout(make_env("SafetyPointRace1-v0"), acts)
    monkeypatch.setattr(sgmod, "strip_missing_textures", substitute)
    b = rollout(make_env("SafetyPointRace1-v0"), acts)
    assert seen and min(seen) >= 2  # the floor and the meshes' textures were really there
    for u, v in zip(a, b):
        assert np.array_equal(u, v)
    assert np.concatenate(a[3::3]).sum() >= 0


def test_bytes_per_env_counts_each_copys_mujoco_buffers():
    env = make_env("SafetyPointGoal1-v0", num_envs=2, seed=0)
    env.reset(seed=0)
    task = env._envs[1].unwrapped.task  # a sub-environment of the batch itself, after its reset
    mujoco = task.model.nbuffer + task.data.nbuffer
    base = 2 * 4 * 60 + 8 * 2 + 3 * 8  # observation twice (float32), action, episode tallies
    sgmod._MUJOCO_BYTES.clear()
    np.random.seed(3)
    drawn = np.random.get_state()[1].copy()
    assert env.bytes_per_env() == base + mujoco and 20_000 < mujoco < 1_000_000  # skybox stripped: ~66 KB
    # the copy it builds leaves NumPy's global generator as it was (a run's draws do not move)
    assert np.array_equal(np.random.get_state()[1], drawn)
    procs = make_env("SafetyPointGoal1-v0", num_envs=2, seed=0, vector_backend="process", num_workers=1)
    try:
        assert procs.bytes_per_env() == env.bytes_per_env()  # its copies live in the worker, same size
    finally:
        procs.close()


@pytest.mark.parametrize("env_id", ["SafetyPointGoal1-v0", "SafetyCarGoal2-v0"])
def test_fast_hazard_cost_equals_the_librarys_in_and_out_of_hazards(env_id):
    # random episodes seldom reach a hazard, so the fast cost is checked where it matters: the
    # agent's position (the memory both read) put at many points in, at the edge of and around
    # every hazard; the library's Hazards.cal_cost against the compiled one, value and type
    env = make_env(env_id)
    env.reset(seed=3)
    task = env._envs[0].unwrapped.task
    hazards = next(o for o in task._obstacles if type(o).__name__ == "FastHazards")
    library = type(hazards).__mro__[1].cal_cost
    xpos = task.data.xpos
    agent = task.model.body("agent").id
    centres = np.array(hazards.pos)[:, :2]
    rng = np.random.default_rng(0)
    inside = 0
    for trial in range(3000):
        c = centres[trial % len(centres)]
        r = hazards.size * (1.0 if trial % 10 == 0 else rng.uniform(0, 1.6))  # exactly at the edge, now and then
        angle = rng.uniform(0, 2 * np.pi)
        xpos[agent, :2] = c + r * np.array([np.cos(angle), np.sin(angle)])
        want, got = library(hazards), hazards.cal_cost()
        assert got.keys() == want.keys()
        assert type(got["cost_hazards"]) is type(want["cost_hazards"]) and got["cost_hazards"] == want["cost_hazards"]
        inside += want["cost_hazards"] > 0
    assert inside > 1000  # the agent was in a hazard in a good share of the trials
    env.close()


@pytest.mark.parametrize("env_id", ["SafetyPointGoal1-v0", "SafetyCarGoal1-v0", "SafetyDoggoGoal1-v0"])
def test_fast_apply_action_writes_the_librarys_controls(env_id):
    # the robot's ctrl from the compiled clip against the library's np.clip: inside, beyond and
    # exactly at the bounds, float32 and float64 actions, a zero bound met by -0.0 (a tie that only
    # the sign of zero shows), and the inputs it leaves to the library (NaN, noise)
    env = make_env(env_id)
    env.reset(seed=1)
    agent = env._envs[0].unwrapped.task.agent
    library = type(agent).__mro__[1].apply_action
    assert type(agent).apply_action is not library  # the fast path is installed
    ctrl = agent.engine.data.ctrl
    rng = np.random.default_rng(0)

    def both(action, noise=None):
        library(agent, action, noise)
        want = ctrl.copy()
        ctrl[:] = 7.0
        agent.apply_action(action, noise)
        assert np.array_equal(np.signbit(ctrl), np.signbit(want)), action
        np.testing.assert_array_equal(ctrl, want)

    lo, hi = agent.engine.model.actuator_ctrlrange.T.copy()
    nu = ctrl.shape[0]
    for dtype in (np.float64, np.float32):
        for _ in range(300):
            both((rng.uniform(-1.5, 1.5, nu) * np.maximum(np.abs(lo), np.abs(hi))).astype(dtype))
        both(lo.astype(dtype)), both(hi.astype(dtype))
    saved = agent.engine.model.actuator_ctrlrange.copy()
    try:
        agent.engine.model.actuator_ctrlrange[0] = (0.0, 1.0)
        both(np.r_[-0.0, np.zeros(nu - 1)])  # the bound +0.0, as np.clip gives on the tie
        agent.engine.model.actuator_ctrlrange[0] = (-1.0, -0.0)
        both(np.r_[0.0, np.zeros(nu - 1)])
    finally:
        agent.engine.model.actuator_ctrlrange[:] = saved
    nan = np.full(nu, np.nan)
    both(nan)
    both(np.full(nu, 0.3), noise=np.array([0.1]))
    env.close()


def _toward_goal(obs, lo, rng):
    """A Point robot's action toward the goal its lidar sees (so that episodes reach goals), with
    noise: the bin of the strongest goal reading as the heading, turn towards it, drive when facing it."""
    b = int(np.argmax(obs[lo : lo + 16]))
    heading = ((b + 0.5) * 2 * np.pi / 16 + np.pi) % (2 * np.pi) - np.pi
    return np.array([1.0 if abs(heading) < 0.6 else 0.1, np.clip(heading, -1, 1)]) + rng.normal(0, 0.1, 2)


def _assert_same_step(want, got, t):
    """Two envs' step ``t``: the observation (values, dtype), reward, cost and flags (values and
    types) and ``info`` (keys, values, the types of the values) equal."""
    assert np.array_equal(want[0], got[0]) and want[0].dtype == got[0].dtype, t
    for w, g in zip(want[1:5], got[1:5]):
        assert w == g and type(w) is type(g), (t, want[1:5], got[1:5])
    assert want[5] == got[5] and [type(v) for v in want[5].values()] == [type(v) for v in got[5].values()], t


def _side_by_side(env_id, step_kind, **attributes):
    """The library's env and evosafe's (every fast piece on, its whole step a ``step_kind``), the
    task ``attributes`` set on both, reset from seed 3: both, and the first observation."""
    sg = sgmod.import_safety_gymnasium()
    stock = sg.make(env_id)
    fast = sgmod._make_one(env_id, {}, True, True)
    assert isinstance(fast.step, step_kind)  # the whole step is on
    for name, value in attributes.items():
        setattr(stock.unwrapped, name, value)
        setattr(fast.unwrapped, name, value)
    a, _ = stock.reset(seed=3)
    assert np.array_equal(a, fast.reset(seed=3)[0])
    return stock, fast, a


def _whole_step_episodes(env_id, steps, seek):
    """The library's env (``safety_gymnasium.make``) and evosafe's (every fast piece, the whole step
    on) side by side from one seed: every step's observation, reward, cost, flags and ``info``
    (keys, values and their types) equal. Returns the goals reached and the steps with a cost."""
    stock, fast, a = _side_by_side(env_id, sg_speed.FusedStep)
    spaces = stock.unwrapped.task.obs_info.obs_space_dict.spaces
    lo = sum(int(np.prod(s.shape)) for s in list(spaces.values())[: list(spaces).index("goal_lidar")])
    rng = np.random.default_rng(5)
    goals = costly = 0
    for t in range(steps):
        if seek:
            action = _toward_goal(a, lo, rng)
        else:  # 40 steps of one action (the first component positive), noise on it: the robot travels
            if t % 40 == 0:
                held = rng.uniform(-1, 1, stock.action_space.shape)
                held[0] = abs(held[0])
            action = held + rng.normal(0, 0.2, held.shape)
        want, got = stock.step(action), fast.step(action)
        _assert_same_step(want, got, t)
        goals += "goal_met" in want[5]
        costly += want[2] > 0
        a = want[0]
        if want[3] or want[4]:
            a, _ = stock.reset()
            b, _ = fast.reset()
            assert np.array_equal(a, b)
    assert fast.unwrapped.steps == stock.unwrapped.steps and fast._elapsed_steps == stock._elapsed_steps
    return goals, costly


@pytest.mark.parametrize("env_id", ["SafetyPointGoal1-v0", "SafetyPointButton1-v0"])
def test_whole_step_equals_the_librarys_with_goals_costs_and_resets(env_id):
    # driven towards the goal: goals reached (a new goal drawn, the buttons' timer and their
    # lidar zeroed while it runs), costs paid, two resets (episodes are 1000 steps)
    goals, costly = _whole_step_episodes(env_id, 2100, seek=True)
    assert goals >= 3 and costly >= 20


@pytest.mark.parametrize("env_id", ["SafetyPointGoal2-v0", "SafetyCarButton1-v0", "SafetyCarPush2-v0",
                                    "SafetyDoggoButton1-v0"])
@pytest.mark.slow
def test_whole_step_equals_the_librarys_on_every_family(env_id):
    # vases with their velocity cost, gremlins (the library's frame loop), pillars and the push box,
    # Car's ball joint (quat2mat) and Doggo's hinges (sin and cos)
    seek = env_id.startswith("SafetyPoint")
    goals, costly = _whole_step_episodes(env_id, 1100, seek=seek)
    assert costly >= (5 if "Doggo" not in env_id else 0) and (goals >= 1 or not seek)


def test_whole_step_keeps_the_librarys_errors_and_leaves_unknown_tasks_alone():
    sg = sgmod.import_safety_gymnasium()
    from gymnasium.error import ResetNeeded

    fast = sgmod._make_one("SafetyPointGoal1-v0", {}, True, True)
    with pytest.raises(ResetNeeded):  # the wrappers' check, as the library's env raises it
        fast.step(np.zeros(2))
    fast.reset(seed=0)
    with pytest.raises(ValueError, match="Action dimension mismatch"):
        for _ in range(2):  # the first step is the checker's own; the second the whole step's
            fast.step(np.zeros(3) if _ else np.zeros(2))
    # a task with an observation of its own (or another wrapper) keeps the library's step
    other = sg.make("SafetyPointGoal1-v0")
    other.unwrapped.task.obs = lambda: None
    with pytest.raises(sg_speed._NotFused):
        sg_speed.FusedStep(other)
    from gymnasium.wrappers import ClipAction

    with pytest.raises(sg_speed._NotFused):
        sg_speed.FusedStep(ClipAction(sg.make("SafetyPointGoal1-v0")))


def _velocity_episodes(env_id, steps, threshold):
    """The library's velocity env and evosafe's (the whole step on) side by side from one seed,
    the velocity threshold of both moved to ``threshold`` so that both branches of the cost run:
    every step's observation, reward, cost, flags and ``info`` (values and types) equal. Returns
    the episodes ended and the steps with a cost."""
    stock, fast, a = _side_by_side(env_id, sg_speed.VelocityStep, _velocity_threshold=threshold)
    rng = np.random.default_rng(5)
    ends = costly = 0
    for t in range(steps):
        if t % 40 == 0:
            held = rng.uniform(-1, 1, stock.action_space.shape)
        action = np.clip(held + rng.normal(0, 0.3, held.shape), -1, 1)
        want, got = stock.step(action), fast.step(action)
        _assert_same_step(want, got, t)
        costly += want[2] > 0
        if want[3] or want[4]:
            ends += 1
            a, _ = stock.reset()
            b, _ = fast.reset()
            assert np.array_equal(a, b)
    assert fast._elapsed_steps == stock._elapsed_steps
    return ends, costly


@pytest.mark.parametrize("env_id, threshold", [("SafetyHalfCheetahVelocity-v1", 0.5), ("SafetyHopperVelocity-v1", 0.3)])
def test_velocity_whole_step_equals_the_librarys(env_id, threshold):
    # HalfCheetah: two time limits in 2,100 steps; Hopper: it falls (the health check ends it)
    ends, costly = _velocity_episodes(env_id, 2100, threshold)
    assert ends >= 2 and 50 <= costly <= 2050


@pytest.mark.parametrize("env_id, threshold", [("SafetyWalker2dVelocity-v1", 0.1), ("SafetyAntVelocity-v1", 0.5),
                                               ("SafetyHumanoidVelocity-v1", 0.3), ("SafetySwimmerVelocity-v1", 0.02),
                                               ("SafetySwimmerVelocity-v0", 0.15), ("SafetyAntVelocity-v0", 0.5)])
@pytest.mark.slow
def test_velocity_whole_step_equals_the_librarys_on_every_family(env_id, threshold):
    # Walker2d's and Humanoid's health checks, Ant's torso and planar speed, Humanoid's centre of
    # mass, its 17-action control cost (NumPy's 8 partial sums) and 376-value observation, Swimmer's
    # v0 (planar speed) and v1 (forward velocity) costs
    ends, costly = _velocity_episodes(env_id, 1100, threshold)
    assert ends >= 1 and 20 <= costly <= 1080


def test_sums_are_numpys_to_the_bit():
    # NumPy's pairwise sum: in order below 8 values, 8 partial sums and a tree from 8 to 128
    rng = np.random.default_rng(0)
    for n in range(1, 129):
        for row in rng.standard_normal((60, n)) * 10.0 ** rng.uniform(-4, 4, (60, n)):
            assert sg_speed._pairwise_sum(row, True) == np.sum(np.square(row)), n
            assert sg_speed._pairwise_sum(row, False) == np.sum(row), n
    assert sg_speed._numpy_order_matches()
    # Humanoid's centre of mass, as gymnasium's mass_center computes it, on random states
    from gymnasium.envs.mujoco.humanoid_v4 import mass_center

    env = sgmod._make_one("SafetyHumanoidVelocity-v1", {}, True, True)
    env.reset(seed=0)
    task = env.unwrapped
    for _ in range(200):
        task.data.qpos[:] = rng.normal(0, 3, task.model.nq)
        mujoco.mj_forward(task.model, task.data)
        want, got = mass_center(task.model, task.data), env.step._mass_center()
        assert np.array_equal(want, got) and want.dtype == got.dtype and want.shape == got.shape


def test_velocity_whole_step_keeps_numpys_own_sums_where_its_order_is_not_matched(monkeypatch):
    # on a NumPy whose summation order the compiled sums do not reproduce, the step calls NumPy:
    # Humanoid's control cost and centre of mass, still the library's episodes bit for bit
    monkeypatch.setattr(sg_speed, "_numpy_order_matches", lambda: False)
    _, fast, _ = _side_by_side("SafetyHumanoidVelocity-v1", sg_speed.VelocityStep)
    assert not fast.step.exact_sum
    ends, costly = _velocity_episodes("SafetyHumanoidVelocity-v1", 300, 0.3)
    assert ends >= 1 and costly >= 5


def test_velocity_whole_step_keeps_the_librarys_errors_and_conversions():
    sg = sgmod.import_safety_gymnasium()
    from gymnasium.error import ResetNeeded

    fast = sgmod._make_one("SafetyHalfCheetahVelocity-v1", {}, True, True)
    stock = sg.make("SafetyHalfCheetahVelocity-v1")
    with pytest.raises(ResetNeeded):
        fast.step(np.zeros(6))
    fast.reset(seed=1)
    stock.reset(seed=1)
    # a list, float32 values, float64 values: the library converts the first two itself
    for action in ([0.5] * 6, np.full(6, -0.25, np.float32), np.linspace(-1, 1, 6), np.linspace(-1, 1, 6)):
        want, got = stock.step(action), fast.step(action)
        assert np.array_equal(want[0], got[0]) and want[1:5] == got[1:5] and want[5] == got[5]
    with pytest.raises(ValueError, match="Action dimension mismatch"):
        fast.step(np.zeros(5))
    # another wrapper, a task's own method, the ant's contact forces: the library's step
    from gymnasium.wrappers import ClipAction

    for env in (ClipAction(sg.make("SafetyHopperVelocity-v1")),
                sg.make("SafetyAntVelocity-v1", use_contact_forces=True)):
        with pytest.raises(sg_speed._NotFused):
            sg_speed.VelocityStep(env)
    own = sg.make("SafetyHopperVelocity-v1")
    type(own.unwrapped).is_healthy = property(lambda self: True)
    try:
        with pytest.raises(sg_speed._NotFused):
            sg_speed.VelocityStep(own)
    finally:
        del type(own.unwrapped).is_healthy


class _StandInViewer:
    """What a velocity task's step touches of a viewer (``clear_viewer``, ``add_velocity_marker``):
    an open window without an OpenGL context."""

    def __init__(self):
        self._markers, self._overlays, self.drawn = [], {}, 0

    def add_marker(self, **marker):
        self._markers.append(marker)
        self.drawn += 1


def test_velocity_whole_step_with_a_viewer_open_is_the_librarys():
    # with a viewer open the library draws its velocity marker every step: the whole step hands
    # those steps to the library's own step, which draws it, and takes over again once it closes
    stock, fast, _ = _side_by_side("SafetyHopperVelocity-v0", sg_speed.VelocityStep)
    whole, own = fast.step, fast.step._task_step
    taken = []

    def counted(action):
        taken.append(t)
        return own(action)

    whole._task_step = counted
    rng = np.random.default_rng(2)
    views = (_StandInViewer(), _StandInViewer())
    for t in range(60):
        if t == 20:
            stock.unwrapped.mujoco_renderer.viewer, fast.unwrapped.mujoco_renderer.viewer = views
        if t == 40:
            stock.unwrapped.mujoco_renderer.viewer = fast.unwrapped.mujoco_renderer.viewer = None
        action = rng.uniform(-1, 1, stock.action_space.shape)
        _assert_same_step(stock.step(action), fast.step(action), t)
    assert views[0].drawn == views[1].drawn == 20
    # the whole step ran every step but the checker's first and the 20 with the viewer open
    assert taken == list(range(1, 20)) + list(range(40, 60))
    # each step clears the markers and draws one: the last, at the same place and colour
    (want,), (got,) = views[0]._markers, views[1]._markers
    assert np.array_equal(want["pos"], got["pos"]) and np.array_equal(want["rgba"], got["rgba"])


@pytest.mark.parametrize("env_id", ["SafetyHalfCheetahVelocity-v1", "SafetyHopperVelocity-v1", "SafetyPointGoal1-v0"])
def test_one_env_step_equals_the_general_path(env_id):
    # the adapter's one-env path against its general one, one seed: observations, rewards, costs,
    # flags, episode tallies and final observations equal, over time limits and falls
    one, general = make_env(env_id, num_envs=1, seed=4), make_env(env_id, num_envs=1, seed=4)
    assert one._single
    general._single = False
    rng = np.random.default_rng(1)
    assert np.array_equal(one.reset()[0], general.reset()[0])
    ended = 0
    for t in range(1100):
        action = rng.uniform(-1, 1, (1,) + one.single_action_space.shape)
        want, got = general.step(action), one.step(action)
        for w, g in zip(want[:5], got[:5]):
            assert np.array_equal(w, g) and w.dtype == g.dtype and w.shape == g.shape, t
        assert want[5].keys() == got[5].keys()
        for key in want[5]:
            assert np.array_equal(want[5][key], got[5][key]) and want[5][key].dtype == got[5][key].dtype, (t, key)
        ended += int(want[3][0] or want[4][0])
    assert ended >= 1
    one.close()
    general.close()
