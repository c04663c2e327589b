"""The trainer end to end: bootstrapping, learning, logs, checkpoints, resume, errors, export."""

import csv
import os
import pickle
import signal
import subprocess
import sys
import time

import numpy as np
import pytest
import torch

from evosafe import checkpoint as ckpt
from evosafe.agent import Agent
from evosafe.config import make_config
from evosafe.errors import EvosafeError, TrainingStopped
from evosafe.rollout import EpisodeLog, RolloutBuffer, collect
from evosafe.rundir import check_new_run, init_run_dir
from evosafe.trainer import Trainer

SMALL = {"num_envs": 4, "steps_per_epoch": 256, "batch_size": 64, "update_iters": 2, "tensorboard": False,
         "env_options": {"max_steps": 100}}


def cli(*args, **kw):
    return subprocess.run([sys.executable, "-m", "evosafe.cli", *args], capture_output=True, text=True, **kw)


def new_trainer(tmp_path, **over):
    cfg = make_config({**SMALL, "run_dir": str(tmp_path / "run"), **over})
    check_new_run(cfg, overwrite=False)
    t = Trainer(cfg)
    init_run_dir(t.cfg)  # as the trainer resolved it (update_backend auto: the path that runs)
    return t


def test_rollout_bootstraps_truncation_from_final_obs():
    from evosafe import make_env

    cfg = make_config({"obs_normalize": False})
    env = make_env("TurtleBot3Nav-v0", num_envs=2, seed=0, max_steps=2)
    finals = {}
    step = env.step

    def spy(a):
        out = step(a)
        finals[len(finals)] = out[5]["final_obs"].copy()
        return out

    env.step = spy
    agent = Agent(29, 2, cfg)
    buf = RolloutBuffer(5, 2, 29, 2)
    obs, _ = env.reset()
    last = collect(env, agent, buf, obs, EpisodeLog(10), np.random.default_rng(0))
    assert buf.dones[:, 0].tolist() == [False, True, False, True, False]
    assert not buf.terminated.any()
    with torch.no_grad():
        v_final = agent.values(torch.from_numpy(finals[1]))[0]
        v_last = agent.values(torch.from_numpy(last))[0]
    assert torch.allclose(buf.next_values_r[1], v_final)  # truncated: the cut state's value
    assert torch.allclose(buf.next_values_r[0], buf.values_r[1])  # inside an episode: next value
    assert torch.allclose(buf.next_values_r[4], v_last)  # end of rollout: bootstrap
    assert not torch.allclose(buf.next_values_r[1], buf.values_r[2])  # not the reset state's value
    # the batched log-probs are those of the stored actions under the rollout policy
    ref = torch.distributions.Normal(agent.actor(torch.from_numpy(buf.obs)), agent.log_std.exp())
    assert torch.allclose(buf.logp, ref.log_prob(torch.from_numpy(buf.actions)).sum(-1), atol=1e-5)
    assert np.allclose(agent.numpy_actor()(buf.obs[0]), agent.actor(torch.from_numpy(buf.obs[0])).detach().numpy(), atol=1e-6)


@pytest.mark.slow
def test_ppo_beats_random_policy_on_turtlebot3(tmp_path):
    from evosafe.evaluation import run_episodes

    t = new_trainer(tmp_path, steps=8192 * 12, num_envs=32, steps_per_epoch=8192, batch_size=1024,
                    update_iters=10, env_options={"max_steps": 250})
    untrained = run_episodes(t.agent, "TurtleBot3Nav-v0", {"max_steps": 250}, 32, seed=500)[0].mean()
    t.train(progress=False)
    trained = run_episodes(t.agent, "TurtleBot3Nav-v0", {"max_steps": 250}, 32, seed=500)[0].mean()
    from evosafe import make_env

    env = make_env("TurtleBot3Nav-v0", num_envs=32, seed=500, max_steps=250)
    env.reset(seed=[500 + i for i in range(32)])
    rng = np.random.default_rng(0)
    rand = sum(env.step(rng.uniform(-1, 1, (32, 2)))[1] for _ in range(250)).mean()
    assert trained > rand + 1.5 and trained > untrained + 1.5, (trained, untrained, rand)


def test_progress_csv_tensorboard_and_config(tmp_path):
    t = new_trainer(tmp_path, steps=256 * 3, tensorboard=True, env_options={"max_steps": 50}, update_iters=20,
                    actor_lr=0.003)
    t.train(progress=False)
    run = tmp_path / "run"
    rows = list(csv.DictReader(open(run / "progress.csv")))
    assert len(rows) == 3
    for col in ("Metrics/EpRet", "Metrics/EpCost", "Metrics/EpLen", "TotalEnvSteps", "Train/Epoch", "Time/FPS"):
        assert col in rows[0]
    assert [int(r["TotalEnvSteps"]) for r in rows] == [256, 512, 768]
    assert [int(r["Train/Epoch"]) for r in rows] == [0, 1, 2]
    for r in rows:  # FPS: the epoch's steps over its time; the total time adds up the epochs
        assert float(r["Time/FPS"]) == pytest.approx(256 / float(r["Time/Epoch"]), rel=1e-3)
    assert float(rows[-1]["Time/Total"]) == pytest.approx(sum(float(r["Time/Epoch"]) for r in rows), rel=1e-3)
    assert float(rows[-1]["Metrics/EpLen"]) == 50.0
    for r in rows:  # the diagnostics PPO's users expect: a share, and explained variances <= 1
        assert 0.0 <= float(r["Train/ClipFraction"]) <= 1.0
        assert float(r["Value/ExplainedVariance/reward"]) <= 1.0
        assert "Value/ExplainedVariance/cost" in r
    assert any(float(r["Train/ClipFraction"]) > 0 for r in rows)  # 20 passes at lr 3e-3 move some ratios past 0.2
    assert any(f.startswith("events.out.tfevents") for f in os.listdir(run / "tb"))
    cfg = open(run / "config.yaml").read()
    assert "steps_per_epoch: 256" in cfg and "max_steps: 50" in cfg


@pytest.mark.slow
def test_sigkill_then_resume_reaches_the_same_weights(tmp_path):
    args = ["train", "--steps", str(256 * 8), "--num-envs", "4", "--steps-per-epoch", "256", "--batch-size", "32",
            "--update-iters", "6", "--checkpoint-every", "2", "--tensorboard", "false", "--no-progress",
            "--env-options", "max_steps=60", "--seed", "3"]
    a = tmp_path / "a"
    b = tmp_path / "b"
    assert cli(*args, "--run-dir", str(a)).returncode == 0
    proc = subprocess.Popen([sys.executable, "-m", "evosafe.cli", *args, "--run-dir", str(b)],
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    deadline = time.time() + 120
    progress = b / "progress.csv"
    while time.time() < deadline:
        if progress.exists() and len(progress.read_text().splitlines()) >= 4:  # header + 3 epochs
            break
        time.sleep(0.005)
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    state = ckpt.load(str(b / "checkpoints" / "latest.pt"))
    assert 2 <= state["epoch"] < 8 and not state["finished"], "the kill must land mid-run"
    r = cli("train", "--resume", str(b), "--no-progress")
    assert r.returncode == 0, r.stderr
    sa = ckpt.load(str(a / "checkpoints" / "latest.pt"))
    sb = ckpt.load(str(b / "checkpoints" / "latest.pt"))
    assert sb["finished"] and sb["epoch"] == 8
    for k, v in sa["agent"].items():
        assert torch.equal(v, sb["agent"][k]), k
    ra = list(csv.DictReader(open(a / "progress.csv")))
    rb = list(csv.DictReader(open(b / "progress.csv")))
    assert [r["Train/Epoch"] for r in rb] == [str(i) for i in range(8)]
    assert [r["Metrics/EpRet"] for r in ra] == [r["Metrics/EpRet"] for r in rb]


def test_atomic_checkpoint_survives_a_failed_write(tmp_path, monkeypatch):
    path = str(tmp_path / "c.pt")
    ckpt.save(path, {"x": torch.ones(3)})

    def broken(obj, fh):
        fh.write(b"partial garbage")
        raise KeyboardInterrupt  # as if killed mid-write

    monkeypatch.setattr(torch, "save", broken)
    with pytest.raises(KeyboardInterrupt):
        ckpt.save(path, {"x": torch.zeros(3)})
    monkeypatch.undo()
    assert torch.equal(torch.load(path, weights_only=True)["x"], torch.ones(3))  # the old file, whole
    assert os.listdir(tmp_path) == ["c.pt"]


class Exploit:
    def __reduce__(self):
        return (os.system, (f"touch {Exploit.marker}",))


@pytest.mark.slow
def test_crafted_pickle_is_refused(tmp_path):
    t = new_trainer(tmp_path, steps=256)
    t.train(progress=False)
    Exploit.marker = str(tmp_path / "pwned")
    with open(tmp_path / "run" / "checkpoints" / "latest.pt", "wb") as fh:
        pickle.dump({"format": "evosafe-checkpoint-1", "agent": Exploit()}, fh)
    with pytest.raises(EvosafeError, match="refusing to load"):
        ckpt.load(str(tmp_path / "run" / "checkpoints" / "latest.pt"))
    r = cli("eval", str(tmp_path / "run"))
    assert r.returncode == 2 and "refusing to load" in r.stderr
    assert not os.path.exists(Exploit.marker)


def test_non_finite_values_stop_training_and_keep_last_checkpoint(tmp_path):
    t = new_trainer(tmp_path, steps=256 * 6, checkpoint_every=1)
    step = t.env.step
    calls = {"n": 0}

    def poisoned(a):
        calls["n"] += 1
        out = list(step(a))
        if calls["n"] > 64 * 2 + 10:  # inside the third epoch (64 steps per epoch)
            out[1] = out[1] * np.nan
        return tuple(out)

    t.env.step = poisoned
    with pytest.raises(TrainingStopped, match="epoch 2.*last good checkpoint"):
        t.train(progress=False)
    assert ckpt.load(str(tmp_path / "run" / "checkpoints" / "latest.pt"))["epoch"] == 2


def test_a_bad_option_is_refused_before_torch_is_imported():
    # importing torch takes most of a mistake's answer (about 3 of 4.7 s here); the options come first
    code = ("import sys, evosafe\n"
            "try:\n    evosafe.train(algo='ppo', steps=0)\nexcept evosafe.EvosafeError as e:\n    print(e)\n"
            "print('torch' in sys.modules)")
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    assert r.stdout.splitlines() == ["steps must be > 0, got 0", "False"], r.stdout


@pytest.mark.slow
def test_user_errors_are_one_line_exit_2_and_write_nothing(tmp_path):
    run = tmp_path / "r"
    cases = [
        ["--algo", "nope"], ["--env", "Nope-v0"], ["--steps", "0"], ["--actor-lr", "-1"],
        ["--steps-per-epoch", "100", "--num-envs", "3"], ["--hidden-sizes", "0"],
    ]
    for extra in cases:
        r = cli("train", "--run-dir", str(run), "--no-progress", *extra)
        assert r.returncode == 2, (extra, r.stderr)
        assert len(r.stderr.strip().splitlines()) == 1, r.stderr
        assert not run.exists(), extra
    bad = tmp_path / "bad.yaml"
    bad.write_text("stepz: 100\n")
    r = cli("train", "--config", str(bad), "--run-dir", str(run))
    assert r.returncode == 2 and "unknown config key 'stepz'" in r.stderr
    r = cli("train", "--resume", str(tmp_path))
    assert r.returncode == 2 and "not an evosafe run directory" in r.stderr
    ok = cli("train", "--run-dir", str(run), "--steps", "256", *sum([[f"--{k.replace('_', '-')}", str(v)] for k, v in
             {"num_envs": 4, "steps_per_epoch": 256, "batch_size": 64, "update_iters": 1}.items()], []), "--no-progress")
    assert ok.returncode == 0, ok.stderr
    before = (run / "progress.csv").read_text()
    again = cli("train", "--run-dir", str(run), "--steps", "256", "--no-progress")
    assert again.returncode == 2 and "finished run" in again.stderr and "--overwrite" in again.stderr
    assert (run / "progress.csv").read_text() == before


@pytest.mark.slow
def test_config_file_and_flags_precedence(tmp_path):
    yml = tmp_path / "c.yaml"
    yml.write_text("steps: 512\nnum_envs: 4\nsteps_per_epoch: 256\nbatch_size: 64\nupdate_iters: 1\ngamma: 0.9\n"
                   "tensorboard: false\nenv_options: {max_steps: 40}\n")
    run = tmp_path / "r"
    r = cli("train", "--config", str(yml), "--gamma", "0.95", "--run-dir", str(run), "--no-progress")
    assert r.returncode == 0, r.stderr
    import yaml

    cfg = yaml.safe_load(open(run / "config.yaml"))
    assert cfg["gamma"] == 0.95 and cfg["steps"] == 512 and cfg["env_options"] == {"max_steps": 40}
    assert cfg["hidden_sizes"] == [64, 64]


@pytest.mark.slow
def test_eval_render_and_onnx_export_match_torch(tmp_path):
    import imageio.v2 as imageio
    import onnxruntime as ort

    t = new_trainer(tmp_path, steps=512)
    t.train(progress=False)
    run = str(tmp_path / "run")
    r = cli("eval", run, "--episodes", "3")
    assert r.returncode == 0 and "EpRet" in r.stdout and "EpCost" in r.stdout
    assert "3 episodes (seeds 10000..10002):" in r.stdout
    assert "1 episode (seed 7):" in cli("eval", run, "--episodes", "1", "--seed", "7").stdout
    r = cli("render", run, "--steps", "20", "--out", str(tmp_path / "ep.gif"))
    assert r.returncode == 0, r.stderr
    assert len(imageio.mimread(tmp_path / "ep.gif")) == 21
    r = cli("export", run, "--out", str(tmp_path / "p.onnx"))
    assert r.returncode == 0, r.stderr
    from evosafe.evaluation import load_agent

    agent, _ = load_agent(run)
    assert agent.obs_norm.count.item() > 100  # the normaliser's statistics came with the weights
    obs = np.random.default_rng(0).uniform(0, 1, (50, 29)).astype(np.float32) * 3
    sess = ort.InferenceSession(str(tmp_path / "p.onnx"))
    got = sess.run(None, {"obs": obs})[0]
    want = np.clip(agent.policy()(obs), -1, 1)
    assert np.allclose(got, want, atol=1e-5)


def test_trains_on_safety_gymnasium(tmp_path):
    t = new_trainer(tmp_path, env="SafetyPointGoal1-v0", num_envs=1, steps=200, steps_per_epoch=100,
                    batch_size=50, update_iters=1, env_options={})
    row = t.train(progress=False)
    assert row["TotalEnvSteps"] == 200 and t.agent.actor[0].in_features == 60


def test_a_users_callback_sees_every_step_adds_its_columns_and_resumes(tmp_path):
    """A callback appended to Trainer.callbacks: its on_step sees every env step of the rollout
    (4 envs x 64 steps = 256 observations an epoch), its columns reach progress.csv, its state
    goes into the checkpoint under its key and comes back on a resume."""
    from evosafe.callbacks import Callback
    from evosafe.logging import read_rows

    class Count(Callback):
        key = "count"

        def __init__(self):
            self.seen = 0
            self.unsafe = 0.0

        def on_step(self, obs, cost):
            assert obs.shape[0] == cost.shape[0] == 4
            self.seen += len(obs)
            self.unsafe += float(np.sum(cost))

        def after_update(self, trainer, data):
            return {"User/Seen": self.seen, "User/Samples": len(data["obs"])}

        def state_dict(self):
            return {"seen": self.seen, "unsafe": self.unsafe}

        def load_state_dict(self, s):
            self.seen, self.unsafe = s["seen"], s["unsafe"]

    t = new_trainer(tmp_path, steps=512, checkpoint_every=1)
    cb = Count()
    t.callbacks.append(cb)
    t.train(progress=False)
    rows = read_rows(str(tmp_path / "run" / "progress.csv"))
    assert [float(r["User/Seen"]) for r in rows] == [256.0, 512.0]
    assert [float(r["User/Samples"]) for r in rows] == [256.0, 256.0]  # the epoch's batch, after the update
    state = ckpt.load(ckpt.checkpoint_path(str(tmp_path / "run")))
    assert state["count"] == {"seen": 512, "unsafe": cb.unsafe} and state["evolution"] is None
    from evosafe import run_state

    again = Trainer(t.cfg)  # as a resume does: build the trainer, then restore each callback by its key
    other = Count()
    again.callbacks.append(other)
    run_state.restore(again, state)
    assert other.seen == 512 and other.unsafe == cb.unsafe and again.epoch == 2
    again.close()
