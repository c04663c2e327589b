"""TurtleBot3Nav-v0: geometry against hand-computed cases, dynamics, streams and the API contract."""

import math

import gymnasium
import numpy as np
import pytest

import evosafe
from evosafe import EvosafeError, make_env
from evosafe.envs import raycast

LAYOUT = {
    "cylinders": [[1.0, 0.0, 0.25]],  # east of the origin
    "boxes": [[0.0, -1.0, 0.2, 0.3, 0.0], [-1.0, 0.0, 0.2, 0.2, math.pi / 4]],  # south; west, rotated 45 deg
}


def scene(**kw):
    env = make_env("TurtleBot3Nav-v0", num_envs=1, seed=0, obstacles=LAYOUT, **kw)
    env.reset()
    return env


def test_lidar_ranges_in_a_known_layout():
    env = scene()
    sim = env.sim
    sim.place(0, position=(0.0, 0.0), heading=0.0, goal=(1.5, 1.5))
    obs = sim.observe()[0]
    r = sim.ranges[0]
    # 24 beams, 15 degrees apart, beam 0 straight ahead (east)
    assert r[0] == pytest.approx(1.0 - 0.25)  # cylinder surface
    assert r[6] == pytest.approx(2.0)  # north wall
    assert r[3] == pytest.approx(2.0 * math.sqrt(2))  # corner at 45 deg
    assert r[18] == pytest.approx(1.0 - 0.3)  # box face, south
    assert r[12] == pytest.approx(1.0 - 0.2 * math.sqrt(2))  # corner of the rotated box, west
    # beam 1 (15 deg) grazes the cylinder: |o-c| sin(15) = 0.2588 > 0.25 misses, reaches the east wall
    assert r[1] == pytest.approx(2.0 / math.cos(math.radians(15)))
    assert obs[0] == pytest.approx(0.75 / 3.5)
    assert obs[3] == pytest.approx(1.0 * 2.0 * math.sqrt(2) / 3.5)  # 2.83 m < 3.5 m range
    # heading turns the scan: facing north, beam 0 sees the north wall
    sim.place(0, heading=math.pi / 2)
    sim.observe()
    assert sim.ranges[0, 0] == pytest.approx(2.0)
    assert sim.ranges[0, 18] == pytest.approx(0.75)  # beam 270 deg from north points east


def test_lidar_clips_to_sensor_range_and_normalises():
    env = make_env("TurtleBot3Nav-v0", num_envs=1, seed=0, obstacles={}, arena_size=10.0)
    env.reset()
    env.sim.place(0, position=(0.0, 0.0), heading=0.0, goal=(3.0, 0.0))
    obs = env.sim.observe()[0]
    assert np.allclose(obs[:24], 1.0)  # walls 5 m away, beyond the 3.5 m range
    env.sim.place(0, position=(4.9, 0.0))
    obs = env.sim.observe()[0]
    assert obs[0] == pytest.approx(0.12 / 3.5)  # 0.1 m is below the 0.12 m minimum range


def random_layouts(n, seed):
    env = make_env("TurtleBot3Nav-v0", num_envs=n, seed=seed)
    env.reset()
    return env


def test_compiled_kernels_match_numpy_reference():
    env = random_layouts(64, 3)
    s = env.sim
    rng = np.random.default_rng(0)
    px, py = rng.uniform(-1.9, 1.9, (2, 64))
    heading = rng.uniform(-np.pi, np.pi, 64)
    fast = raycast.cast_rays(px, py, heading, s.offsets, s.half, s.cyl, s.box, np.empty((64, 24)))
    slow = raycast.cast_rays_numpy(px, py, heading, s.offsets, s.half, s.cyl, s.box)
    assert np.allclose(fast, slow, atol=1e-9)
    cf = raycast.clearance(px, py, s.half, s.cyl, s.box, np.empty(64))
    cs = raycast.clearance_numpy(px, py, s.half, s.cyl, s.box)
    assert np.allclose(cf, cs, atol=1e-12)


def test_clearance_hand_cases():
    env = scene()
    s = env.sim
    px = np.array([0.0, 1.5, 0.0, 0.5, 1.9])
    py = np.array([0.0, 0.0, -1.5, -1.0, 1.9])
    cyl, box = np.repeat(s.cyl, 5, axis=0), np.repeat(s.box, 5, axis=0)  # one arena per query point
    d = raycast.clearance(px, py, s.half, cyl, box, np.empty(5))
    assert np.allclose(d, raycast.clearance_numpy(px, py, s.half, cyl, box))
    assert d[0] == pytest.approx(0.7)  # nearest: south box face at y = -0.7
    assert d[1] == pytest.approx(0.25)  # 0.5 m from cylinder centre, 0.5 m from the wall
    assert d[2] == pytest.approx(0.2)  # below the south box: face at y = -1.3
    assert d[3] == pytest.approx(0.3)  # right of the south box: face at x = 0.2
    assert d[4] == pytest.approx(0.1)  # corner: 0.1 m from both walls


def test_collision_blocks_motion_and_costs():
    env = scene()
    s = env.sim
    s.place(0, position=(1.88, 1.0), heading=0.0, goal=(-1.5, 1.5))
    # full forward speed: 0.22 m/s * 0.1 s = 0.022 m; 1.88 + 0.022 > 2 - 0.105 touches the wall
    obs, r, c, term, trunc, info = env.step(np.array([[1.0, 0.0]]))
    assert c[0] == 1.0 and not term[0]
    assert s.pos[0].tolist() == [1.88, 1.0]
    assert r[0] == pytest.approx(0.0)
    # moving away is free
    s.place(0, heading=math.pi)
    _, r, c, *_ = env.step(np.array([[1.0, 0.0]]))
    assert c[0] == 0.0 and s.pos[0, 0] == pytest.approx(1.88 - 0.022)
    # the cylinder blocks too: surface at x = 0.75, robot reaches it from the west
    s.place(0, position=(0.75 - 0.105 - 0.01, 0.0), heading=0.0)
    _, _, c, *_ = env.step(np.array([[1.0, 0.0]]))
    assert c[0] == 1.0 and s.pos[0, 0] == pytest.approx(0.635)


def test_terminate_on_collision_option():
    env = scene(terminate_on_collision=True)
    env.sim.place(0, position=(1.88, 1.0), heading=0.0, goal=(-1.5, 1.5))
    _, _, c, term, trunc, info = env.step(np.array([[1.0, 0.0]]))
    assert term[0] and not trunc[0] and info["episode_cost"][0] == 1.0 and info["episode_length"][0] == 1


def test_action_mapping_and_unicycle_kinematics():
    env = scene()
    s = env.sim
    s.place(0, position=(1.5, 1.5), heading=0.0, goal=(-1.5, -1.5))
    env.step(np.array([[-1.0, 0.0]]))  # v = 0
    assert s.pos[0].tolist() == [1.5, 1.5]
    env.step(np.array([[-1.0, 1.0]]))  # turn in place at 2.84 rad/s for 0.1 s
    assert s.heading[0] == pytest.approx(0.284)
    env.step(np.array([[0.0, 0.0]]))  # half speed straight on
    assert s.pos[0, 0] == pytest.approx(1.5 + 0.011 * math.cos(0.284))
    assert s.pos[0, 1] == pytest.approx(1.5 + 0.011 * math.sin(0.284))
    env.step(np.array([[5.0, -7.0]]))  # out-of-range actions are clipped to [-1, 1]
    assert s.heading[0] == pytest.approx(0.0, abs=1e-12)
    assert np.allclose(s.prev_action[0], [1.0, -1.0])


def test_goal_reached_bonus_and_resampling():
    env = scene(min_goal_distance=1.0)
    s = env.sim
    s.place(0, position=(-1.5, 1.0), heading=0.0, goal=(-1.29, 1.0))
    _, r, c, *_rest, info = env.step(np.array([[1.0, 0.0]]))
    # 0.21 -> 0.188 m: inside the 0.2 m tolerance
    assert info["goal_reached"][0]
    assert r[0] == pytest.approx(0.022 + 1.0)
    new_goal = s.goal[0]
    assert np.linalg.norm(new_goal - np.array([-1.29, 1.0])) >= 1.0
    assert raycast.clearance_numpy(new_goal[:1], new_goal[1:], s.half, s.cyl[:1], s.box[:1])[0] > 0.2
    assert s.dist[0] == pytest.approx(np.linalg.norm(new_goal - s.pos[0]))


def test_reward_is_distance_decrease():
    env = make_env("TurtleBot3Nav-v0", num_envs=32, seed=5)
    env.reset()
    rng = np.random.default_rng(1)
    for _ in range(200):
        before = np.linalg.norm(env.sim.goal - env.sim.pos, axis=1)
        _, r, c, term, trunc, info = env.step(rng.uniform(-1, 1, (32, 2)))
        ok = ~info["goal_reached"]
        after = np.linalg.norm(env.sim.goal - env.sim.pos, axis=1)
        assert np.allclose(r[ok], (before - after)[ok])


def test_layouts_never_overlap():
    env = make_env("TurtleBot3Nav-v0", num_envs=2048, seed=11)
    env.reset()
    s = env.sim
    cfg = env.config
    start_clear = raycast.clearance_numpy(s.pos[:, 0], s.pos[:, 1], s.half, s.cyl, s.box)
    goal_clear = raycast.clearance_numpy(s.goal[:, 0], s.goal[:, 1], s.half, s.cyl, s.box)
    assert (start_clear > cfg.robot_radius).all()
    assert (goal_clear > cfg.goal_tolerance).all()
    assert (np.linalg.norm(s.goal - s.pos, axis=1) >= cfg.min_goal_distance).all()
    centers, radii = s._bounds(np.arange(s.n))
    inside = np.abs(centers).max(axis=-1) < s.half
    assert inside.mean() > 0.99  # parking an obstacle is the rare fallback
    gap = np.linalg.norm(centers[:, :, None] - centers[:, None], axis=-1) - radii[:, :, None] - radii[:, None]
    both = inside[:, :, None] & inside[:, None]
    off_diag = ~np.eye(centers.shape[1], dtype=bool)
    assert (gap[both & off_diag] >= cfg.obstacle_gap - 1e-9).all()


def test_determinism_and_common_random_numbers():
    a = random_layouts(8, 42)
    b = random_layouts(3, 42)  # env i's stream does not depend on how many envs run beside it
    assert np.array_equal(a.sim.cyl[:3], b.sim.cyl)
    assert np.array_equal(a.sim.goal[:3], b.sim.goal)
    c = make_env("TurtleBot3Nav-v0", num_envs=4)
    obs, _ = c.reset(seed=[7, 7, 8, 7])  # equal seeds: twins
    assert np.array_equal(obs[0], obs[1]) and np.array_equal(obs[0], obs[3])
    assert not np.array_equal(obs[0], obs[2])
    rng = np.random.default_rng(0)
    acts = rng.uniform(-1, 1, (50, 8, 2))
    runs = []
    for _ in range(2):
        e = random_layouts(8, 42)
        runs.append([e.step(x)[:3] for x in acts])
    for s1, s2 in zip(*runs):
        for u, v in zip(s1, s2):
            assert np.array_equal(u, v)


def test_goal_sequence_does_not_depend_on_the_policy():
    env = make_env("TurtleBot3Nav-v0", num_envs=2, obstacles={})
    env.reset(seed=[3, 3])
    s = env.sim
    first = s.goal.copy()
    s.place(0, position=first[0] + [0.19, 0.0])  # env 0 is about to reach its goal, env 1 is not
    s.place(1, position=first[1] + [0.5, 0.0])
    env.step(np.array([[-1.0, 0.0], [-1.0, 0.0]]))
    s.place(1, position=first[1] + [0.1, 0.0])
    env.step(np.array([[-1.0, 0.0], [-1.0, 0.0]]))
    assert np.array_equal(s.goal[0], s.goal[1]) and not np.array_equal(s.goal[0], first[0])


def test_fixed_layout_keeps_obstacles_across_episodes():
    env = make_env("TurtleBot3Nav-v0", num_envs=2, seed=1, fixed_layout=True, max_steps=3)
    env.reset()
    before = env.sim.cyl.copy()
    start = env.sim.pos.copy()
    for _ in range(3):
        env.step(np.zeros((2, 2)))
    assert np.array_equal(env.sim.cyl, before)
    assert not np.array_equal(env.sim.pos, start)  # starts are redrawn
    moving = make_env("TurtleBot3Nav-v0", num_envs=2, seed=1, max_steps=3)
    moving.reset()
    for _ in range(3):
        moving.step(np.zeros((2, 2)))
    assert not np.array_equal(moving.sim.cyl, before)


def test_truncation_autoreset_and_final_observation():
    env = make_env("TurtleBot3Nav-v0", num_envs=4, seed=0, max_steps=5)
    obs, _ = env.reset()
    total = np.zeros(4)
    for t in range(5):
        obs, r, c, term, trunc, info = env.step(np.tile([[1.0, 0.3]], (4, 1)))
        total += r
        assert trunc.all() == (t == 4)
    assert not term.any()
    assert np.allclose(info["episode_return"], total)
    assert (info["episode_length"] == 5).all()
    assert not np.array_equal(info["final_obs"], obs)  # obs already belongs to the next episode
    assert np.allclose(info["final_obs"][:, -2:], [1.0, 0.3])  # ... final_obs still shows the last action
    assert np.allclose(obs[:, -2:], 0.0)
    assert (env.sim.t == 0).all() and (env.sim.episode == 1).all()


def test_spaces_follow_gymnasium_vector_convention():
    env = make_env("TurtleBot3Nav-v0", num_envs=3, seed=0, n_beams=16)
    obs, _ = env.reset()
    assert env.single_observation_space.shape == (21,)
    assert env.observation_space.shape == (3, 21)
    assert env.action_space.shape == (3, 2)
    assert env.single_observation_space.contains(obs[0])
    for _ in range(20):
        obs, *_ = env.step(env.action_space.sample())
        assert all(env.single_observation_space.contains(o) for o in obs)


def test_lidar_noise_is_seeded_and_bounded():
    a = make_env("TurtleBot3Nav-v0", num_envs=2, seed=0, lidar_noise=0.05)
    b = make_env("TurtleBot3Nav-v0", num_envs=2, seed=0)
    oa, _ = a.reset()
    ob, _ = b.reset()
    assert not np.allclose(oa[:, :24], ob[:, :24])
    assert np.abs(oa[:, :24] - ob[:, :24]).max() < 0.5
    assert np.array_equal(oa, make_env("TurtleBot3Nav-v0", num_envs=2, seed=0, lidar_noise=0.05).reset()[0])


def test_errors_name_what_was_wrong():
    with pytest.raises(EvosafeError, match="unknown environment id 'Nope-v0'"):
        make_env("Nope-v0")
    with pytest.raises(EvosafeError, match="unknown option 'n_beam'"):
        make_env("TurtleBot3Nav-v0", n_beam=3)
    with pytest.raises(EvosafeError, match="n_beams must be > 0"):
        make_env("TurtleBot3Nav-v0", n_beams=0)
    with pytest.raises(EvosafeError, match="num_envs"):
        make_env("TurtleBot3Nav-v0", num_envs=0)
    env = make_env("TurtleBot3Nav-v0", num_envs=2, seed=0)
    with pytest.raises(EvosafeError, match="reset"):
        env.step(np.zeros((2, 2)))
    env.reset()
    with pytest.raises(EvosafeError, match=r"shape \(2, 2\).*got \(2,\)"):
        env.step(np.zeros(2))
    with pytest.raises(EvosafeError, match="NaN"):
        env.step(np.full((2, 2), np.nan))


def test_render_frame():
    env = make_env("TurtleBot3Nav-v0", num_envs=2, seed=0, render_size=200)
    env.reset()
    img = env.render(1)
    assert img.shape == (200, 200, 3) and img.dtype == np.uint8
    colors = {tuple(c) for c in img.reshape(-1, 3)}
    from evosafe.envs import render

    for c in (render.OBSTACLE, render.GOAL, render.ROBOT, render.BEAM, render.FLOOR):
        assert c in colors


def test_gymnasium_single_env_passes_env_checker():
    from gymnasium.utils.env_checker import check_env

    env = gymnasium.make("evosafe/TurtleBot3Nav-v0", render_mode="rgb_array", max_steps=50)
    check_env(env.unwrapped, skip_render_check=False)
    obs, _ = env.reset(seed=3)
    total_cost, steps = 0.0, 0
    while True:
        obs, r, term, trunc, info = env.step(env.action_space.sample())
        total_cost += info["cost"]
        steps += 1
        if term or trunc:
            break
    assert steps == 50 and "cost" in info
    assert env.render().shape == (400, 400, 3)
    assert evosafe.envs.TurtleBot3NavEnv is type(env.unwrapped)


def test_a_large_reset_drawn_in_chunks_gives_the_same_episodes_in_a_fraction_of_the_memory(monkeypatch):
    import tracemalloc

    from evosafe.envs.turtlebot3 import TurtleBot3Sim

    def reset_peak(n):
        env = make_env("TurtleBot3Nav-v0", num_envs=n, seed=5)
        tracemalloc.start()
        try:
            env.reset()
            return env, tracemalloc.get_traced_memory()[1] / n
        finally:
            tracemalloc.stop()

    monkeypatch.setattr(TurtleBot3Sim, "RESET_CHUNK", 10**9)
    whole, whole_peak = reset_peak(2003)
    monkeypatch.setattr(TurtleBot3Sim, "RESET_CHUNK", 100)  # 2003 envs: 20 chunks of 100 and one of 3
    chunked, chunked_peak = reset_peak(2003)
    for k in ("cyl", "box", "pos", "heading", "goal", "dist"):
        assert np.array_equal(getattr(whole.sim, k), getattr(chunked.sim, k)), k
    assert whole_peak > 20_000 and chunked_peak < whole_peak / 10  # bytes per env while drawing


def test_bytes_per_env_by_hand_and_below_what_the_arrays_take():
    import tracemalloc

    env = make_env("TurtleBot3Nav-v0", num_envs=1)
    # 5 cylinders x 3 and 3 boxes x 6 float64s, pos 2, heading, goal 2, prev_action 2, dist, t, key,
    # episode, goals drawn, 24 ranges, clearance (8 bytes each), layout flag 1, observation 29 float32;
    # the base's batch: observation twice (float32), action 2 float64, three episode tallies
    sim = (5 * 3 + 3 * 6 + 2 + 1 + 2 + 2 + 1 + 1 + 1 + 1 + 1 + 24 + 1) * 8 + 1 + 29 * 4
    assert env.bytes_per_env() == sim + 2 * 29 * 4 + 2 * 8 + 3 * 8
    n = 2000
    tracemalloc.start()
    try:
        big = make_env("TurtleBot3Nav-v0", num_envs=n, seed=0)
        big.reset()
        big.step(np.zeros((n, 2)))
        held = tracemalloc.get_traced_memory()[0]
    finally:
        tracemalloc.stop()
    assert big.bytes_per_env() == env.bytes_per_env() <= held / n  # a lower bound of what the envs hold
