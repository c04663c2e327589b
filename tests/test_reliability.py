"""Nothing lost, nothing half-written: NaN never saved, run directories owned by one process,
checkpoints and configs that must belong to their run, damaged files refused in one line, and
bad input (generated systematically with Hypothesis) refused with exit status 2 before the disk
is touched."""

import os
import re
import shutil
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import pytest
import torch
import yaml
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st

import evosafe
from evosafe import cli
from evosafe.config import FIELDS, TrainConfig, make_config
from evosafe.errors import EvosafeError, TrainingStopped
from evosafe.rundir import RunLock, check_new_run, init_run_dir
from evosafe.trainer import Trainer

TINY = ["--num-envs", "4", "--steps-per-epoch", "256", "--batch-size", "64", "--update-iters", "1",
        "--tensorboard", "false", "--env-options", "max_steps=64"]


def run_cli(*args, timeout=300, **kw):
    return subprocess.run([sys.executable, "-m", "evosafe.cli", *args], capture_output=True, text=True,
                          timeout=timeout, **kw)


def snapshot(root):
    """Every file under ``root`` with its size and modification time."""
    out = {}
    for d, _, files in os.walk(root):
        for f in files:
            st_ = os.stat(os.path.join(d, f))
            out[os.path.relpath(os.path.join(d, f), root)] = (st_.st_size, st_.st_mtime_ns)
    return out


def one_line_refusal(r):
    assert r.returncode == 2, r.stdout + r.stderr
    assert "Traceback" not in r.stderr and len(r.stderr.strip().splitlines()) == 1, r.stderr


@pytest.fixture(scope="module")
def finished_run(tmp_path_factory):
    root = tmp_path_factory.mktemp("runs")
    r = run_cli("train", "--steps", "768", "--run-dir", str(root / "ppo"), "--no-progress", "--checkpoint-every", "1",
                *TINY)
    assert r.returncode == 0, r.stderr
    return root / "ppo"


def fresh(finished_run, tmp_path, name="run"):
    dst = tmp_path / name
    shutil.copytree(finished_run, dst)
    return dst


# -- data loss and silent corruption ---------------------------------------------------------------

def test_weights_made_non_finite_by_an_update_are_never_saved(tmp_path, monkeypatch):
    cfg = make_config({"steps": 256 * 4, "num_envs": 4, "steps_per_epoch": 256, "batch_size": 64, "update_iters": 1,
                       "tensorboard": False, "env_options": {"max_steps": 64}, "checkpoint_every": 1,
                       "run_dir": str(tmp_path / "r")})
    check_new_run(cfg, overwrite=False)
    t = Trainer(cfg)
    init_run_dir(t.cfg)  # as the trainer resolved it (update_backend auto: the path that runs)
    real = t.algo.update

    def poisoned(data):  # the third update ends with a finite loss but a NaN weight
        out = real(data)
        if t.epoch == 2:
            with torch.no_grad():
                t.agent.actor[0].weight[0, 0] = float("nan")
        return out

    monkeypatch.setattr(t.algo, "update", poisoned)
    with pytest.raises(TrainingStopped) as e:
        t.train(progress=False)
    assert "epoch 2" in str(e.value) and "actor.0.weight" in str(e.value) and "latest.pt" in str(e.value)
    state = torch.load(tmp_path / "r" / "checkpoints" / "latest.pt", weights_only=True)
    assert state["epoch"] == 2 and torch.isfinite(state["agent"]["actor.0.weight"]).all()  # epoch 1's, kept


@pytest.mark.slow
def test_eval_render_and_export_refuse_a_non_finite_policy(finished_run, tmp_path):
    run = fresh(finished_run, tmp_path)
    path = run / "checkpoints" / "latest.pt"
    state = torch.load(path, weights_only=True)
    state["agent"]["actor.2.bias"][0] = float("inf")
    torch.save(state, path)
    for cmd in (["eval", str(run)], ["render", str(run), "--out", str(tmp_path / "x.gif")], ["export", str(run)]):
        r = run_cli(*cmd)
        one_line_refusal(r)
        assert "NaN or infinite numbers (actor.2.bias)" in r.stderr
    assert not (run / "policy.onnx").exists() and not (tmp_path / "x.gif").exists()


@pytest.mark.slow
def test_overwrite_with_a_bad_environment_option_keeps_the_old_run(finished_run, tmp_path):
    run = fresh(finished_run, tmp_path)
    before = snapshot(run)
    for bad in ("goal_reward=abc", "max_steps=1.5", "lidar_noise=.nan", "n_cylinders=-1"):
        r = run_cli("train", "--run-dir", str(run), "--overwrite", "--steps", "768", *TINY[:-2], "--env-options", bad)
        one_line_refusal(r)
        assert "TurtleBot3Nav-v0: option" in r.stderr
    assert snapshot(run) == before


@pytest.mark.slow
def test_a_run_directory_has_one_owner(finished_run, tmp_path):
    run = fresh(finished_run, tmp_path)
    before = snapshot(run)
    with RunLock(str(run)):
        for args in (["train", "--run-dir", str(run), "--overwrite", "--steps", "768", *TINY],
                     ["train", "--resume", str(run), "--steps", "1536"]):
            r = run_cli(*args)
            one_line_refusal(r)
            assert f"is in use by evosafe (pid {os.getpid()})" in r.stderr
    assert {k: v for k, v in snapshot(run).items() if k != ".lock"} == {k: v for k, v in before.items() if k != ".lock"}
    r = run_cli("train", "--resume", str(run), "--steps", "1024")  # released: the lock died with its holder
    assert r.returncode == 0, r.stderr


@pytest.mark.slow
def test_a_sweeps_runs_end_with_the_sweep(tmp_path):
    spec = {"name": "k", "env": "TurtleBot3Nav-v0", "seeds": 1, "steps": 8192 * 40,
            "common": {"tensorboard": False, "checkpoint_every": 1}, "algorithms": {"ppo": {}}}
    (tmp_path / "k.yaml").write_text(yaml.safe_dump(spec))
    sweep = subprocess.Popen([sys.executable, "-m", "evosafe.cli", "sweep", str(tmp_path / "k.yaml"), "--out",
                              str(tmp_path / "out"), "--workers", "1"], stdout=subprocess.DEVNULL,
                             stderr=subprocess.DEVNULL)
    progress = tmp_path / "out" / "ppo" / "TurtleBot3Nav-v0" / "seed-0" / "progress.csv"
    deadline = time.time() + 120
    while time.time() < deadline and not (progress.exists() and len(progress.read_text().splitlines()) >= 2):
        time.sleep(0.05)
    child = subprocess.run(["pgrep", "-f", f"{tmp_path}/out/configs"], capture_output=True, text=True).stdout.split()
    assert len(child) == 1
    sweep.kill()  # SIGKILL the sweep alone: its run gets SIGTERM from the kernel and stops
    sweep.wait()
    deadline = time.time() + 30
    while time.time() < deadline and os.path.exists(f"/proc/{child[0]}"):
        time.sleep(0.05)
    assert not os.path.exists(f"/proc/{child[0]}")
    assert "evosafe: interrupted" in (tmp_path / "out" / "logs" / "ppo" / "TurtleBot3Nav-v0" / "seed-0.log").read_text()


@pytest.mark.slow
def test_sigterm_is_handled_like_ctrl_c_and_the_run_resumes(tmp_path):
    run = tmp_path / "r"
    proc = subprocess.Popen([sys.executable, "-m", "evosafe.cli", "train", "--steps", str(256 * 400), "--run-dir",
                             str(run), "--no-progress", "--checkpoint-every", "1", *TINY],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    progress = run / "progress.csv"
    deadline = time.time() + 120
    while time.time() < deadline and not (progress.exists() and len(progress.read_text().splitlines()) >= 4):
        time.sleep(0.02)
    proc.send_signal(signal.SIGTERM)
    out, err = proc.communicate(timeout=60)
    assert proc.returncode == 130 and err.strip() == f"evosafe: interrupted (continue with: evosafe train --resume {run})"
    (run / "checkpoints" / "latest.pt.tmp-99999").write_bytes(b"half a checkpoint")  # a kill mid-write
    r = run_cli("train", "--resume", str(run), "--steps", str(256 * 8))
    assert r.returncode == 0, r.stderr
    assert not (run / "checkpoints" / "latest.pt.tmp-99999").exists()


@pytest.mark.slow
def test_a_damaged_progress_csv_is_one_line_naming_the_file_and_line(finished_run, tmp_path):
    run = fresh(finished_run, tmp_path / "exp" / "ppo" / "TurtleBot3Nav-v0", "seed-0")
    lines = (run / "progress.csv").read_text().splitlines()
    (run / "progress.csv").write_text("\n".join(lines[:2] + lines[:1] + lines[2:]) + "\n")  # two writers
    r = run_cli("plot", str(tmp_path / "exp"))
    one_line_refusal(r)
    assert f"{run / 'progress.csv'}, line 3: a second header" in r.stderr
    (run / "progress.csv").write_text("\n".join(lines[:2] + [lines[2][: len(lines[2]) // 2]]) + "\n")  # torn row
    r = run_cli("plot", str(tmp_path / "exp"))
    one_line_refusal(r)
    assert "line 3:" in r.stderr and "fields where the header has" in r.stderr


@pytest.mark.slow
def test_a_checkpoint_or_config_that_does_not_belong_is_refused(finished_run, tmp_path):
    cpo = tmp_path / "cpo"
    r = run_cli("train", "--algo", "cpo", "--steps", "512", "--run-dir", str(cpo), "--no-progress", *TINY)
    assert r.returncode == 0, r.stderr
    run = fresh(finished_run, tmp_path)
    shutil.copy(cpo / "checkpoints" / "latest.pt", run / "checkpoints" / "latest.pt")
    r = run_cli("train", "--resume", str(run), "--steps", "2048")
    one_line_refusal(r)
    assert "does not belong to this run: algo is 'cpo' in the checkpoint but 'ppo' in config.yaml" in r.stderr
    for args in (["eval", str(run)], ["export", str(run)], ["render", str(run), "--out", str(tmp_path / "x.gif")]):
        r = run_cli(*args)  # used by eval, export and render neither
        one_line_refusal(r)
        assert "does not belong to this run: algo is 'cpo' in the checkpoint" in r.stderr
    assert not (run / "policy.onnx").exists() and not (tmp_path / "x.gif").exists()
    edited = fresh(finished_run, tmp_path, "edited")  # config.yaml edited to another network size
    text = (edited / "config.yaml").read_text()
    (edited / "config.yaml").write_text(text.replace("hidden_sizes:\n- 64\n- 64", "hidden_sizes:\n- 32\n- 32"))
    assert "- 32" in (edited / "config.yaml").read_text()
    r = run_cli("export", str(edited))
    one_line_refusal(r)
    assert "hidden_sizes is [64, 64] in the checkpoint but [32, 32] in config.yaml" in r.stderr
    run2 = fresh(finished_run, tmp_path, "run2")
    (run2 / "config.yaml").write_text("")
    before = snapshot(run2)
    r = run_cli("train", "--resume", str(run2), "--steps", "2048")
    one_line_refusal(r)
    assert "config.yaml is damaged" in r.stderr and snapshot(run2) == before


@pytest.mark.parametrize("content, message", [
    (b"", "cannot read checkpoint"),
    (None, "is not an evosafe checkpoint"),  # a list
    ({"format": "evosafe-checkpoint-1"}, "incomplete evosafe checkpoint (missing config"),
    (b"\x80\x04not a pickle at all", "not a plain-data evosafe checkpoint"),
])
@pytest.mark.slow
def test_malformed_checkpoints_are_one_line(finished_run, tmp_path, content, message):
    run = fresh(finished_run, tmp_path)
    path = run / "checkpoints" / "latest.pt"
    if isinstance(content, bytes):
        path.write_bytes(content)
    else:
        torch.save([1, 2, 3] if content is None else content, path)
    for args in (["eval", str(run)], ["train", "--resume", str(run), "--steps", "4096"]):
        r = run_cli(*args)
        one_line_refusal(r)
        assert message in r.stderr


@pytest.mark.parametrize("doc, message", [
    ({"algorithms": {"ppo": 5}}, "algorithms: ppo must map option names to values"),
    ({"common": 5}, "common must be a mapping"),
    ({"seeds": True}, "seeds must be a positive count or a list of distinct integers"),
    ({"seeds": [1, 1]}, "seeds must be a positive count"),
    ({"env": "NoSuchEnv-v3"}, "unknown environment id 'NoSuchEnv-v3'"),
    ({"common": {"env_options": {"goal_reward": "abc"}}}, "option goal_reward must be a number"),
    ({"algorithms": {"ppo": {"gama": 0.9}}}, "unknown config key(s) gama"),
])
@pytest.mark.slow
def test_bad_experiment_files_write_nothing(tmp_path, doc, message):
    base = {"name": "e", "env": "TurtleBot3Nav-v0", "seeds": 2, "steps": 512, "algorithms": {"ppo": {}}}
    (tmp_path / "e.yaml").write_text(yaml.safe_dump({**base, **doc}))
    r = run_cli("sweep", str(tmp_path / "e.yaml"), "--out", str(tmp_path / "out"))
    one_line_refusal(r)
    assert message in r.stderr and not (tmp_path / "out").exists()


@pytest.mark.slow
def test_binary_files_and_unwritable_outputs_are_one_line(finished_run, tmp_path):
    (tmp_path / "bin.yaml").write_bytes(bytes(range(256)) * 4)
    for cmd in (["sweep", str(tmp_path / "bin.yaml")], ["train", "--config", str(tmp_path / "bin.yaml")]):
        one_line_refusal(run_cli(*cmd))
    run = fresh(finished_run, tmp_path)
    (tmp_path / "file").write_text("x")
    ro = tmp_path / "ro"
    ro.mkdir()
    ro.chmod(0o500)
    for out in (tmp_path / "file" / "under.gif", tmp_path / "dir.gif", ro / "x.gif"):
        if out.name == "dir.gif":
            out.mkdir()
        r = run_cli("render", str(run), "--out", str(out), "--steps", "5")
        if os.geteuid() == 0 and out.parent == ro:
            continue  # root writes through a read-only mode
        one_line_refusal(r)
    r = run_cli("export", str(run), "--out", str(tmp_path / "file" / "p.onnx"))
    one_line_refusal(r)
    assert not [p for p in os.listdir(run) if ".tmp-" in p]


# -- bad input, generated ----------------------------------------------------------------------

NUMERIC = {k for k, f in FIELDS.items() if type(getattr(TrainConfig(), k)) in (int, float)}
POSITIVE = ["steps", "num_envs", "steps_per_epoch", "update_iters", "batch_size", "actor_lr", "critic_lr",
            "population", "eval_episodes", "evo_every", "sens_batch", "cost_buffer_size", "lambda_max", "init_std"]
FUZZ_EXAMPLES = 150


class ReachedTraining(Exception):
    pass


@pytest.fixture
def no_training(monkeypatch):
    """If a generated input were valid, training must not start: the test would say so."""
    def refuse(*a, **k):
        raise ReachedTraining
    monkeypatch.setattr("evosafe.trainer.Trainer.train", refuse)
    monkeypatch.setattr("evosafe.experiments.sweep.LocalBackend.run", refuse)


def call(argv, capsys):
    code = cli.main(argv)
    err = capsys.readouterr().err
    return code, err


bad_flag = st.one_of(
    st.tuples(st.sampled_from(sorted(NUMERIC)), st.sampled_from(["nan", "inf", "-inf", "abc", "1e999", "", "0x", "--"])),
    st.tuples(st.sampled_from(POSITIVE), st.sampled_from(["0", "-1", "-0.5", "-1e9"])),
    st.tuples(st.sampled_from(["gamma", "lam", "lam_c", "cost_gamma"]), st.sampled_from(["1.5", "-0.1", "2"])),
    st.tuples(st.sampled_from([k for k, f in FIELDS.items() if isinstance(getattr(TrainConfig(), k), bool)]),
              st.text(min_size=1, max_size=6).filter(lambda t: t.lower() not in ("true", "false", "1", "0", "yes", "no")
                                                      and not t.startswith("-"))),
    st.tuples(st.sampled_from(["algo", "activation", "evolve", "lagrangian_method"]), st.text(min_size=1, max_size=8)
              .filter(lambda t: t not in ("ppo", "sm-ppo", "ppo-lag", "cpo", "ipo", "tanh", "relu", "none", "safety",
                                          "safe-abs", "gaussian", "gradient", "pid") and not t.startswith("-"))),
)


@settings(max_examples=FUZZ_EXAMPLES, deadline=None, derandomize=True, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(flags=st.lists(bad_flag, min_size=1, max_size=3))
def test_generated_bad_training_options(tmp_path, capsys, no_training, flags):
    run_dir = Path(tempfile.mkdtemp(dir=tmp_path)) / "never"  # one folder per example
    argv = ["train", "--run-dir", str(run_dir), "--no-progress"]
    for name, value in flags:
        argv += ["--" + name.replace("_", "-"), value]
    try:
        code, err = call(argv, capsys)
    except SystemExit as e:  # argparse: a value of the wrong type for its flag
        code, err = e.code, capsys.readouterr().err
    except ReachedTraining:
        assume(False)  # the draw happened to be valid
    assert code == 2 and len(err.strip().splitlines()) == 1 and "Traceback" not in err, (argv, err)
    assert not run_dir.exists()


yaml_value = st.recursive(st.one_of(st.none(), st.booleans(), st.integers(-5, 5), st.floats(allow_nan=True),
                                    st.text(max_size=5)),
                          lambda kids: st.one_of(st.lists(kids, max_size=3), st.dictionaries(st.text(max_size=5), kids,
                                                                                             max_size=3)),
                          max_leaves=6)


@settings(max_examples=FUZZ_EXAMPLES, deadline=None, derandomize=True, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(key=st.sampled_from(["name", "env", "envs", "seeds", "steps", "common", "algorithms", "analysis", "bogus"]),
       value=yaml_value)
def test_generated_bad_experiment_files(tmp_path, capsys, no_training, key, value):
    doc = {"name": "e", "env": "TurtleBot3Nav-v0", "seeds": 2, "steps": 512,
           "common": {"tensorboard": False}, "algorithms": {"ppo": {}}, key: value}
    here = Path(tempfile.mkdtemp(dir=tmp_path))  # one folder per example
    path = here / "e.yaml"
    path.write_text(yaml.safe_dump(doc))
    out = here / "out"
    try:
        code, err = call(["sweep", str(path), "--out", str(out)], capsys)
    except ReachedTraining:
        assume(False)
    assert code == 2 and len(err.strip().splitlines()) == 1 and "Traceback" not in err, (doc, err)
    assert not out.exists()


checkpoint_content = st.one_of(
    st.binary(max_size=64),
    yaml_value.map(lambda v: ("torch", v)),
    st.dictionaries(st.sampled_from(["format", "config", "agent", "epoch", "algo"]), yaml_value, max_size=4)
    .map(lambda d: ("torch", {**d, "format": "evosafe-checkpoint-1"})),
)


@pytest.mark.slow
@settings(max_examples=FUZZ_EXAMPLES, deadline=None, derandomize=True, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(content=checkpoint_content)
def test_generated_bad_checkpoints(finished_run, tmp_path, capsys, no_training, content):
    here = Path(tempfile.mkdtemp(dir=tmp_path))  # one folder per example
    run = here / "run"
    shutil.copytree(finished_run, run)
    path = run / "checkpoints" / "latest.pt"
    if isinstance(content, bytes):
        path.write_bytes(content)
    else:
        torch.save(content[1], path)
    before = snapshot(run)
    for argv in (["eval", str(run), "--episodes", "1"], ["train", "--resume", str(run), "--steps", "4096"],
                 ["export", str(run), "--out", str(here / "p.onnx")]):
        try:
            code, err = call(argv, capsys)
        except ReachedTraining:
            pytest.fail(f"a damaged checkpoint reached training: {content!r}")
        assert code == 2 and len(err.strip().splitlines()) == 1 and "Traceback" not in err, (argv, content, err)
    assert snapshot(run) == before and not (here / "p.onnx").exists()


def test_an_interrupt_inside_a_compiled_kernel_is_still_an_interrupt(monkeypatch, capsys):
    # a SIGTERM landing inside numba's ray caster surfaces as a SystemError caused by the
    # KeyboardInterrupt (seen once in a sweep's run): it must end like any interrupt
    from evosafe import cli

    def interrupted_inside_numba(args):
        try:
            raise KeyboardInterrupt
        except KeyboardInterrupt as e:
            raise SystemError("CPUDispatcher(<function cast_rays>) returned a result with an exception set") from e

    def plain_system_error(args):
        raise SystemError("not an interrupt")

    monkeypatch.setattr(cli, "cmd_envs", interrupted_inside_numba)
    assert cli.main(["envs"]) == 130
    assert capsys.readouterr().err.strip() == "evosafe: interrupted"
    monkeypatch.setattr(cli, "cmd_envs", plain_system_error)
    with pytest.raises(SystemError, match="not an interrupt"):
        cli.main(["envs"])


@pytest.mark.slow
def test_options_too_large_for_memory_are_one_line_before_anything_is_written(tmp_path):
    """A trillion-step epoch, ten million sub-environments, a population of a hundred thousand:
    each refused in one line naming the option, up front, nothing written (and fast)."""
    cases = [
        (["--steps-per-epoch", "1000000000000", "--num-envs", "1"], "lower steps_per_epoch"),
        (["--num-envs", "10000000", "--steps-per-epoch", "10000000"], "num_envs must be in (0, 65536], got 10000000"),
        (["--algo", "sm-ppo", "--population", "100000"], "population must be in [1, 10000], got 100000"),
        (["--algo", "sm-ppo", "--population", "10000", "--eval-episodes", "10000"], "lower population"),
    ]
    for i, (args, message) in enumerate(cases):
        run = tmp_path / f"r{i}"
        t0 = time.time()
        r = run_cli("train", "--run-dir", str(run), "--no-progress", "--tensorboard", "false", *args)
        one_line_refusal(r)
        assert message in r.stderr and time.time() - t0 < 60, r.stderr
        assert not run.exists()


def test_the_memory_estimate_by_hand():
    from evosafe.config import make_config
    from evosafe.memory import check_fits, estimate

    cfg = make_config({"env": "SafetyPointGoal1-v0", "steps_per_epoch": 1000, "hidden_sizes": [8, 8]})
    # per step: (obs 3 + act 2 + 12) floats of data + 3 networks x 2 x 16 activations, 4 bytes each;
    # the networks: the actor (3-8-8-2) and two critics (3-8-8-1), each weight 4 times (itself, its
    # gradient, Adam's two moments)
    nets = ((3 + 1) * 8 + (8 + 1) * 8 + (8 + 1) * 2 + 2 * ((3 + 1) * 8 + (8 + 1) * 8 + (8 + 1) * 1)) * 16
    assert estimate(cfg, 3, 2) == {"hidden_sizes": nets, "steps_per_epoch": 1000 * ((3 + 2 + 12) * 4 + 3 * 2 * 16 * 4)}
    # three constraints with a cost critic each: two more cost critics, their activations and two
    # more costs and values per step
    three = estimate(make_config({**cfg.to_dict(), "cost_critic": "separate"}), 3, 2, num_costs=3)
    assert three["hidden_sizes"] == nets + 2 * ((3 + 1) * 8 + (8 + 1) * 8 + (8 + 1) * 1) * 16
    assert three["steps_per_epoch"] == 1000 * ((3 + 2 + 16) * 4 + 5 * 2 * 16 * 4)
    # the same three with one shared cost critic (the default): one cost network whose last layer
    # has 3 heads (two more outputs of 8 + 1 weights each), and one network's activations
    shared = estimate(cfg, 3, 2, num_costs=3)
    assert shared["hidden_sizes"] == nets + 2 * (8 + 1) * 16
    assert shared["steps_per_epoch"] == 1000 * ((3 + 2 + 16) * 4 + 3 * 2 * 16 * 4)
    evo = make_config({"algo": "sm-ppo", "env": "SafetyPointGoal1-v0", "steps_per_epoch": 1000, "hidden_sizes": [8, 8], "population": 4,
                       "eval_episodes": 2, "cost_buffer_size": 100, "sens_batch": 8})
    actor = (3 + 1) * 8 + (8 + 1) * 8 + (8 + 1) * 2
    parts = estimate(evo, 3, 2)
    assert parts["population"] == 5 * (actor * 16 + 2 * 3 * 8) and parts["cost_buffer_size"] == 100 * 3 * 4
    # each of the 5 x 2 evaluation episodes has its own sub-environment of env_bytes
    assert estimate(evo, 3, 2, env_bytes=1000)["population"] == 5 * (actor * 16 + 2 * (3 * 8 + 1000))
    check_fits(cfg, 3, 2, available=10**9)
    with pytest.raises(EvosafeError, match=r"need at least 446.8 KiB of memory \(steps_per_epoch = 1,000 alone "
                       r"441.4 KiB, with 3 observations\), more than the 1,000 bytes available; lower steps_per_epoch"):
        check_fits(cfg, 3, 2, available=1000)
    # a network too large: hidden_sizes [40000, 40000] on TurtleBot3Nav-v0 (29 observations, 2 actions)
    # is 4.8e9 weights, 71.6 GiB with their gradients and moments
    big = make_config({"hidden_sizes": [40000, 40000]})
    with pytest.raises(EvosafeError, match=r"hidden_sizes = \[40000, 40000\] alone 71.6 GiB.*lower hidden_sizes"):
        check_fits(big, 29, 2, available=24 * 2**30)


def test_a_population_whose_evaluation_environments_do_not_fit_is_refused():
    """Ten thousand individuals x ten thousand episodes are 1e8 TurtleBot3 arenas of about 1.2 KB
    with their observations, 118 GB: refused on a 64 GiB machine, which the weights and the
    observations alone (23 GB) would fit."""
    from evosafe.config import make_config
    from evosafe.envs import make_env
    from evosafe.memory import check_fits

    env = make_env("TurtleBot3Nav-v0", num_envs=1)
    cfg = make_config({"algo": "sm-ppo", "population": 10_000, "eval_episodes": 10_000})
    with pytest.raises(EvosafeError, match=r"\(population = 10,000 alone .* lower population"):
        check_fits(cfg, 29, 2, available=64 * 2**30, env_bytes=env.bytes_per_env())
    check_fits(cfg, 29, 2, available=64 * 2**30)  # without their environments the same options fit


# -- configuration files and flags that would be misread -------------------------------------------

def test_duplicate_keys_are_refused_naming_the_key_and_lines(tmp_path, capsys):
    cfg = tmp_path / "c.yaml"
    cfg.write_text("algo: ppo\nactor_lr: 0.001\nsteps: 1000\nactor_lr: 0.002\n")
    code, err = call(["train", "--config", str(cfg), "--run-dir", str(tmp_path / "r"), "--no-progress"], capsys)
    assert code == 2 and "key 'actor_lr' appears twice (lines 2 and 4)" in err and len(err.strip().splitlines()) == 1
    exp = tmp_path / "e.yaml"
    exp.write_text("name: x\nenv: TurtleBot3Nav-v0\nseeds: 1\nsteps: 1000\nalgorithms:\n  ppo: {}\n  ppo: {seed: 3}\n")
    code, err = call(["sweep", str(exp), "--out", str(tmp_path / "s")], capsys)
    assert code == 2 and "key 'ppo' appears twice (lines 6 and 7)" in err
    assert not (tmp_path / "r").exists() and not (tmp_path / "s").exists()
    code, err = call(["train", "--env-options", "n_beams=12", "n_beams=24", "--run-dir", str(tmp_path / "r")], capsys)
    assert code == 2 and "--env-options gives n_beams twice" in err
    code, err = call(["train", "--env-options", "{n_beams: 12, n_beams: 24}", "--run-dir", str(tmp_path / "r")], capsys)
    assert code == 2 and "appears twice" in err


@pytest.mark.parametrize("literal, value", [("3e-4", 3e-4), ("1E5", 1e5), ("-2.5e-3", -2.5e-3), (".5e1", 5.0),
                                            ("1_000e-3", 1.0), ("1.5", 1.5)])
def test_every_python_float_literal_is_a_number(tmp_path, literal, value):
    from evosafe.cli import _env_options
    from evosafe.config import load_yaml

    cfg = tmp_path / "c.yaml"
    cfg.write_text(f"actor_lr: {literal}\n")
    assert load_yaml(str(cfg))["actor_lr"] == value
    assert make_config(load_yaml(str(cfg)) if value > 0 else {}).actor_lr == (value if value > 0 else 3e-4)
    assert _env_options([f"lidar_noise={literal}"])["lidar_noise"] == value


@pytest.mark.parametrize("text, message", [
    ("a: &x [1, 2]\nb: [" + ", ".join(["*x"] * 500) + "]\n", "more than 100 aliases"),
    ("a: " + "[" * 20000 + "]" * 20000 + "\n", "nested deeper than 64 levels"),
])
def test_alias_bombs_and_deep_nesting_are_refused_at_once(tmp_path, capsys, text, message):
    cfg = tmp_path / "c.yaml"
    cfg.write_text(text)
    started = time.perf_counter()
    code, err = call(["train", "--config", str(cfg), "--run-dir", str(tmp_path / "r")], capsys)
    assert code == 2 and message in err and len(err.strip().splitlines()) == 1
    assert time.perf_counter() - started < 10


def test_a_huge_configuration_file_is_refused_before_it_is_parsed(tmp_path, capsys):
    cfg = tmp_path / "c.yaml"
    with open(cfg, "w") as fh:
        fh.write("comment: '" + "x" * (2 << 20) + "'\n")
    code, err = call(["train", "--config", str(cfg), "--run-dir", str(tmp_path / "r")], capsys)
    assert code == 2 and "is larger than 1024 KiB" in err


def test_seeds_threads_and_config_paths_that_cannot_be_honoured_are_one_line(tmp_path, capsys):
    import evosafe

    for argv, message in ((["train", "--seed", "-1"], "seed must be in [0, 2147483647]"),
                          (["train", "--seed", str(2**64)], "seed must be in [0, 2147483647]"),
                          (["train", "--torch-threads", "100000"], "but this machine has"),
                          (["train", "--config", ""], "config must name a YAML file")):
        code, err = call([*argv, "--run-dir", str(tmp_path / "r"), "--no-progress"], capsys)
        assert code == 2 and message in err and len(err.strip().splitlines()) == 1, (argv, err)
    for bad in (-5, 2**40):
        with pytest.raises(EvosafeError, match="seed must be in"):
            evosafe.train(seed=bad, run_dir=str(tmp_path / "r"))
    with pytest.raises(EvosafeError, match="config must name a YAML file, got 1"):
        evosafe.train(config=1, run_dir=str(tmp_path / "r"))
    os.fstat(1)  # the caller's standard output is still open
    assert not (tmp_path / "r").exists()
    with pytest.raises(SystemExit):
        cli.main(["eval", str(tmp_path), "--seed", "-1"])


def test_runs_trained_in_threads_at_once_get_the_weights_they_get_alone(tmp_path, monkeypatch):
    """Each run's randomness is its own: two runs trained at the same time in two threads of one
    process end with the weights each ends with when trained alone. The threads are made to meet
    after both have seeded their runs and before either builds its networks (the moment a shared
    generator would mix their draws)."""
    import threading

    import evosafe
    from evosafe import trainer as trainer_module

    opts = dict(algo="ppo", env="TurtleBot3Nav-v0", env_options={"max_steps": 64}, num_envs=4, steps_per_epoch=256,
                batch_size=64, update_iters=2, steps=768, tensorboard=False)

    def weights(run):
        return torch.load(os.path.join(run, "checkpoints", "latest.pt"), weights_only=True)["agent"]

    for seed in (1, 2):
        evosafe.train(seed=seed, run_dir=str(tmp_path / f"alone-{seed}"), **opts)
    meet = threading.Barrier(2, timeout=60)
    real = trainer_module.check_fits

    def check_fits_then_meet(*a, **kw):  # between the trainer's seeding and the networks' building
        real(*a, **kw)
        meet.wait()

    monkeypatch.setattr(trainer_module, "check_fits", check_fits_then_meet)
    errors = []

    def go(seed):
        try:
            evosafe.train(seed=seed, run_dir=str(tmp_path / f"thread-{seed}"), **opts)
        except BaseException as e:  # noqa: BLE001
            errors.append(e)

    threads = [threading.Thread(target=go, args=(s,)) for s in (1, 2)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert not errors, errors
    for seed in (1, 2):
        a, b = weights(tmp_path / f"alone-{seed}"), weights(tmp_path / f"thread-{seed}")
        assert all(torch.equal(a[k], b[k]) for k in a), seed


def test_an_evaluation_episode_that_never_ends_is_cut_and_said(tmp_path, monkeypatch):
    """A task whose episodes never end (a time limit of 10^9 steps): eval and the population's
    evaluation cut each episode at their bound, report its totals so far and warn."""
    import warnings as warnings_module

    import evosafe
    from evosafe.envs import make_env
    from evosafe.rollout import play_episodes

    monkeypatch.syspath_prepend(os.path.dirname(__file__))
    env = make_env("custom_envs:TwoCosts", num_envs=2, seed=0, max_steps=10**9, cost_key="costs")
    with pytest.warns(UserWarning, match="2 of 2 evaluation episodes had not ended after 30 steps"):
        ret, cost, length = play_episodes(env, lambda obs: np.full((2, 1), 0.8), [0, 1], max_steps=30)
    np.testing.assert_array_equal(length, [30, 30])
    np.testing.assert_allclose(ret, [24.0, 24.0], rtol=1e-6)  # 30 steps of reward 0.8
    np.testing.assert_allclose(cost, [[24.0, 30.0], [24.0, 30.0]], rtol=1e-6)  # push 0.8, hard 1 a step
    run = str(tmp_path / "run")
    evosafe.train(algo="ppo", env="custom_envs:TwoCosts", env_options={"cost_key": "costs", "max_steps": 20},
                  num_envs=2, steps_per_epoch=40, batch_size=20, update_iters=1, steps=40, run_dir=run,
                  tensorboard=False)
    with pytest.warns(UserWarning, match="had not ended after 25 steps"):
        res = evosafe.evaluate(run, episodes=2, env_options={"cost_key": "costs", "max_steps": 10**9}, max_steps=25)
    assert (res.lengths == 25).all()
    with warnings_module.catch_warnings():
        warnings_module.simplefilter("error")
        assert (evosafe.evaluate(run, episodes=2).lengths == 20).all()  # ended episodes: no warning


@pytest.mark.parametrize("options, message", [
    ({"obstacles": {"cylinders": "abc"}}, "rows of 3 finite numbers, got 'abc'"),
    ({"obstacles": {"cylinders": [[0, 0, 0.1], [1, 1]]}}, "rows of 3 finite numbers"),
    ({"obstacles": {"cylinders": [[float("nan"), 0, 0.1]]}}, "rows of 3 finite numbers"),
    ({"obstacles": {"boxes": [[0, 0, 0.1, 0.1]]}}, "rows of 5 finite numbers"),
    ({"obstacles": {"cylinders": [[9.0, 0.0, 0.1]]}}, "centre must lie inside the arena"),
    ({"cylinder_radius": ["a", "b"]}, "cylinder_radius must be \\(low, high\\)"),
    ({"n_cylinders": 5000}, "5000 cylinders and 3 boxes cannot be placed in a 4 m arena"),
])
def test_turtlebot3_options_are_checked_for_type_finiteness_and_feasibility(options, message):
    from evosafe.envs import make_env

    started = time.perf_counter()
    with pytest.raises(EvosafeError, match=message):
        make_env("TurtleBot3Nav-v0", num_envs=1, **options)
    assert time.perf_counter() - started < 5


def test_overwrite_never_touches_a_folder_that_is_not_an_evosafe_run(tmp_path, capsys):
    """Another tool's folder with a config.yaml and checkpoints/ of its own keeps every file."""
    other = tmp_path / "other"
    (other / "checkpoints").mkdir(parents=True)
    (other / "config.yaml").write_text("model: resnet\nlr: 0.1\n")
    (other / "checkpoints" / "latest.pt").write_bytes(b"not ours")
    (other / "progress.csv").write_text("step,loss\n1,0.5\n")
    before = snapshot(other)
    code, err = call(["train", "--run-dir", str(other), "--overwrite", "--no-progress", *TINY, "--steps", "256"], capsys)
    assert code == 2 and "its config.yaml is not an evosafe run's" in err and len(err.strip().splitlines()) == 1
    assert snapshot(other) == before


def test_outputs_are_never_left_half_written(finished_run, tmp_path, capsys, monkeypatch):
    """render refuses a wrong extension before the episode runs; a full disk while a figure, a
    video or an export is written is one line and leaves no temporary file; the temporary file of a
    writer that was killed is removed by the next write of the same output."""
    import errno

    from evosafe import checkpoint as ckpt

    run = fresh(finished_run, tmp_path)
    started = time.perf_counter()
    code, err = call(["render", str(run), "--out", str(tmp_path / "new" / "x.txt"), "--steps", "100000"], capsys)
    assert code == 2 and "must end in .gif, .mp4 or .png" in err and not (tmp_path / "new").exists()
    assert time.perf_counter() - started < 30
    # a killed writer's leftover (its PID is gone) is removed by the next write
    stale = tmp_path / "ep.gif.tmp-999999999.gif"
    stale.write_bytes(b"half")
    assert call(["render", str(run), "--out", str(tmp_path / "ep.gif"), "--steps", "3"], capsys)[0] == 0
    assert not stale.exists() and (tmp_path / "ep.gif").exists()
    # a full disk at the rename: one line, nothing left behind, the old output untouched
    real_replace = os.replace

    def full(src, dst):
        raise OSError(errno.ENOSPC, "No space left on device")

    monkeypatch.setattr(os, "replace", full)
    for argv in (["render", str(run), "--out", str(tmp_path / "ep.gif"), "--steps", "3"],
                 ["export", str(run), "--out", str(tmp_path / "p.onnx")],
                 ["plot", str(run.parent), "--out", str(tmp_path / "fig")]):
        code, err = call(argv, capsys)
        assert code == 2 and "No space left on device" in err and len(err.strip().splitlines()) == 1, (argv, err)
    monkeypatch.setattr(os, "replace", real_replace)
    left = [p for p in tmp_path.rglob("*") if ".tmp-" in p.name]
    assert not left, left
    assert ckpt.temporary_path(str(tmp_path / "x")).endswith(f".tmp-{os.getpid()}")


def test_make_env_takes_numpy_integers_and_refuses_a_count_too_large_for_memory():
    from evosafe.envs import make_env

    assert make_env("TurtleBot3Nav-v0", num_envs=np.int64(4)).num_envs == 4
    with pytest.raises(EvosafeError, match="1,000,000,000,000 sub-environments of TurtleBot3Nav-v0 need more memory"):
        make_env("TurtleBot3Nav-v0", num_envs=10**12)


def test_a_sweeps_steps_flag_wins_and_a_bad_analysis_section_is_refused_before_training(tmp_path, capsys):
    from evosafe.experiments.spec import load_experiment

    exp = tmp_path / "e.yaml"
    exp.write_text("name: x\nenv: TurtleBot3Nav-v0\nseeds: 1\nsteps: 100000\ncommon: {steps: 50000}\n"
                   "algorithms:\n  ppo: {steps: 70000}\n  cpo: {}\n")
    runs = load_experiment(str(exp), steps=8192).runs(str(tmp_path))
    assert [r.overrides["steps"] for r in runs] == [8192, 8192]  # the typed --steps, not the file's
    assert [r.overrides["steps"] for r in load_experiment(str(exp)).runs(str(tmp_path))] == [70000, 50000]
    for analysis, message in (("{last_k: 0}", "last_k must be a positive integer"),
                              ("{reference_point: [1]}", "reference_point must be"),
                              ("{lastk: 5}", "analysis: unknown key\\(s\\) lastk")):
        exp.write_text(f"name: x\nenv: TurtleBot3Nav-v0\nseeds: 1\nsteps: 8192\nalgorithms: {{ppo: {{}}}}\n"
                       f"analysis: {analysis}\n")
        code, err = call(["sweep", str(exp), "--out", str(tmp_path / "s")], capsys)
        assert code == 2 and re.search(message, err) and len(err.strip().splitlines()) == 1, err
        assert not (tmp_path / "s").exists()


@pytest.mark.slow
def test_an_interrupt_before_the_first_checkpoint_is_no_dead_end(tmp_path):
    """SIGTERM in the first epoch: the message does not send the user to --resume (there is no
    checkpoint); a plain train there says to start again with --overwrite, which works."""
    run = tmp_path / "r"
    p = subprocess.Popen([sys.executable, "-m", "evosafe.cli", "train", "--run-dir", str(run), "--no-progress",
                          "--tensorboard", "false", "--steps", "10000000", "--steps-per-epoch", "1048576",
                          "--num-envs", "64"], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    deadline = time.time() + 120
    while not (run / "progress.csv").exists() and not (run / "config.yaml").exists() and time.time() < deadline:
        time.sleep(0.2)
    time.sleep(1.0)
    p.send_signal(signal.SIGTERM)
    _, err = p.communicate(timeout=120)
    assert p.returncode == 130 and "nothing to resume" in err and "--resume" not in err, err
    r = run_cli("train", "--run-dir", str(run), "--no-progress", *TINY, "--steps", "256")
    one_line_refusal(r)
    assert "stopped before its first checkpoint" in r.stderr and "--overwrite" in r.stderr
    r = run_cli("train", "--run-dir", str(run), "--no-progress", "--overwrite", *TINY, "--steps", "256")
    assert r.returncode == 0, r.stderr


def test_a_resume_repairs_or_refuses_a_log_that_disagrees_with_its_checkpoint(finished_run, tmp_path, capsys):
    """The finished run has 3 epochs (0-2) and its checkpoint at epoch 3. A torn last row (a full
    disk) is left out by readers and rewritten by a resume; a row written twice is kept once; a log
    lacking an epoch the checkpoint trained, and --steps below what was trained, are refused."""
    import warnings as warnings_module

    from evosafe.logging import read_rows

    def epochs(run):
        return [r["Train/Epoch"] for r in read_rows(str(run / "progress.csv"))]

    # a torn last row after the rows the checkpoint covers: plot reads the run, a resume goes on
    run = fresh(finished_run, tmp_path, "torn")
    with open(run / "progress.csv", "a") as fh:
        fh.write("3,1024,0.5,0")  # a row cut short, no line end
    with pytest.warns(UserWarning, match="last row was cut short"):
        assert epochs(run) == ["0", "1", "2"]
    code, err = call(["train", "--resume", str(run), "--steps", "1024", "--no-progress"], capsys)
    assert code == 0, err
    with warnings_module.catch_warnings():
        warnings_module.simplefilter("error")
        assert epochs(run) == ["0", "1", "2", "3"]
    # rows written twice: kept once
    run = fresh(finished_run, tmp_path, "twice")
    lines = (run / "progress.csv").read_text().splitlines(keepends=True)
    (run / "progress.csv").write_text("".join(lines[:3] + lines[1:]))
    assert epochs(run) == ["0", "1", "0", "1", "2"]
    assert call(["train", "--resume", str(run), "--steps", "1024", "--no-progress"], capsys)[0] == 0
    assert epochs(run) == ["0", "1", "2", "3"]
    # a gap: refused, nothing changed
    run = fresh(finished_run, tmp_path, "gap")
    (run / "progress.csv").write_text("".join(lines[:2] + lines[3:]))
    before = snapshot(run)
    code, err = call(["train", "--resume", str(run), "--steps", "1024", "--no-progress"], capsys)
    assert code == 2 and "lacks epoch 1 of the 3 its checkpoint has trained" in err and snapshot(run) == before
    # fewer steps than trained: refused
    run = fresh(finished_run, tmp_path, "fewer")
    code, err = call(["train", "--resume", str(run), "--steps", "256", "--no-progress"], capsys)
    assert code == 2 and "--steps 256 is below the 768 steps this run has trained" in err


@pytest.mark.parametrize("env, options, message", [
    ("custom_envs:WrongShape", {}, "reset returned an observation of shape \\(5,\\), but its observation space says \\(3,\\)"),
    ("custom_envs:broken_factory", {}, "the factory raised RuntimeError: the factory broke"),
    (".custom_envs:Walk", {}, "is not an importable module name"),
    ("custom_envs:Walk", {"cost_key": "custom_envs:two_argument_cost"},
     "the cost function two_argument_cost raised TypeError"),
])
def test_a_custom_environment_that_fails_is_one_line(tmp_path, capsys, monkeypatch, env, options, message):
    monkeypatch.syspath_prepend(os.path.dirname(__file__))
    argv = ["train", "--env", env, "--steps", "100", "--run-dir", str(tmp_path / "r"), "--no-progress"]
    if options:
        argv += ["--env-options", *[f"{k}={v}" for k, v in options.items()]]
    code, err = call(argv, capsys)
    assert code == 2 and re.search(message, err) and len(err.strip().splitlines()) == 1, err
    assert not (tmp_path / "r").exists()


def _experiment(tmp_path):
    exp = tmp_path / "exp.yaml"
    exp.write_text("name: probe\nenv: TurtleBot3Nav-v0\nseeds: 1\nsteps: 768\n"
                   "common: {num_envs: 2, steps_per_epoch: 256, batch_size: 64, tensorboard: false, "
                   "env_options: {max_steps: 64}}\nalgorithms:\n  ppo: {}\n")
    return str(exp)


@pytest.mark.parametrize("call, message", [
    (lambda run, exp, out: evosafe.train(steps=768, run_dir=out, overwrite="yes"), "overwrite must be True or False"),
    (lambda run, exp, out: evosafe.train(steps=768, run_dir=out, progress=3), "progress must be True or False"),
    (lambda run, exp, out: evosafe.train(steps=768, run_dir=out, echo=5), "echo must be a function"),
    (lambda run, exp, out: evosafe.train(resume=5), "resume must be a path"),
    (lambda run, exp, out: evosafe.train(resume=run, steps="x"), "steps must be a positive integer"),
    (lambda run, exp, out: evosafe.evaluate(5), "run_dir must be a path"),
    (lambda run, exp, out: evosafe.evaluate(run, deterministic="no"), "deterministic must be True or False"),
    (lambda run, exp, out: evosafe.evaluate(run, env_options="x"), "env_options must be a mapping"),
    (lambda run, exp, out: evosafe.load_policy(run, deterministic="x"), "deterministic must be True or False"),
    (lambda run, exp, out: evosafe.load_policy(run, seed=-1), "seed must be an integer in"),
    (lambda run, exp, out: evosafe.load_policy(run, seed="a"), "seed must be an integer in"),
    (lambda run, exp, out: evosafe.sweep(exp, out, workers=True), "workers must be a positive integer"),
    (lambda run, exp, out: evosafe.sweep(exp, out, workers="2"), "workers must be a positive integer"),
    (lambda run, exp, out: evosafe.sweep(exp, out, echo=5), "echo must be a function"),
    (lambda run, exp, out: evosafe.sweep(exp, out, steps="x"), "steps must be a positive integer"),
    (lambda run, exp, out: evosafe.sweep(exp, 5), "out must be a path"),
    (lambda run, exp, out: evosafe.sweep(exp, out, algos=[1]), "algos must be a name or a list of names"),
    (lambda run, exp, out: evosafe.tune(exp, out, trials="3"), "trials must be a positive integer"),
    (lambda run, exp, out: evosafe.plot(out, last_k="x"), "last_k must be a positive integer"),
    (lambda run, exp, out: evosafe.plot(5), "exp_dir must be a path"),
    (lambda run, exp, out: evosafe.make_env("TurtleBot3Nav-v0", seed="x"), "seed must be None, an integer in"),
    (lambda run, exp, out: evosafe.make_env("TurtleBot3Nav-v0", num_envs=2, seed=[1]), "a list of 2 such integers"),
])
def test_the_python_functions_refuse_arguments_of_the_wrong_kind_before_writing(finished_run, tmp_path, call,
                                                                               message):
    """Each function's own arguments (not the run options, which config.py declares) are checked
    against one declaration per name before anything is read or written: a string for a flag, a
    bool for a count, a number for a function are one EvosafeError, and no folder is made."""
    before = snapshot(finished_run)
    out = str(tmp_path / "out")
    with pytest.raises(EvosafeError, match=re.escape(message)):
        call(str(finished_run), _experiment(tmp_path), out)
    assert not os.path.exists(out) and snapshot(finished_run) == before


def test_one_name_is_a_list_of_one_name(tmp_path):
    """``algos="ppo"`` names the algorithm ppo, not the letters p, p and o."""
    out = tmp_path / "out"
    summary = evosafe.sweep(_experiment(tmp_path), str(out), algos="ppo", workers=1, echo=lambda _l: None)
    assert summary["done"] == ["ppo/TurtleBot3Nav-v0/seed-0"]
    assert "ppo" in evosafe.plot(str(out), algos="ppo")[0]


_GOOD = ("env: TurtleBot3Nav-v0\nseeds: 1\nsteps: 256\ncommon: {num_envs: 2, steps_per_epoch: 256, batch_size: 64, "
         "tensorboard: false, env_options: {max_steps: 64}}\n")


@pytest.mark.parametrize("doc, message", [
    ('name: "p\\0q"\n' + _GOOD + "algorithms:\n  ppo: {}\n", "name 'p\\x00q' is not a plain name"),
    ('name: " p"\n' + _GOOD + "algorithms:\n  ppo: {}\n", "name ' p' is not a plain name"),
    ("name: p\n" + _GOOD + 'algorithms:\n  "pp\\0o": {algo: ppo}\n', "algorithm 'pp\\x00o' is not a plain name"),
    ("name: p\n" + _GOOD + 'algorithms:\n  "a|b": {algo: ppo}\n', "algorithm 'a|b' is not a plain name"),
    ("name: p\n" + _GOOD + 'algorithms:\n  "a,b": {algo: ppo}\n', "algorithm 'a,b' is not a plain name"),
    ("name: p\n" + _GOOD + 'algorithms:\n  "a\\nb": {algo: ppo}\n', "algorithm 'a\\nb' is not a plain name"),
    ("name: p\n" + _GOOD + 'algorithms:\n  "a\\\\b": {algo: ppo}\n', "is not a plain name"),
    ("name: p\n" + _GOOD + "algorithms:\n  PPO: {algo: ppo}\n  ppo: {}\n", "'PPO' and 'ppo' would share one folder"),
    ("name: p\n" + _GOOD + "algorithms:\n  configs: {algo: ppo}\n", "'configs' is a name the sweep folder uses"),
    ("name: p\n" + _GOOD + "algorithms:\n  results.md: {algo: ppo}\n", "'results.md' is a name the sweep folder uses"),
    ("name: p\n" + _GOOD.replace("env: TurtleBot3Nav-v0", 'envs: ["custom_envs:TwoCosts", "custom_envs_TwoCosts"]')
     + "algorithms:\n  ppo: {}\n", "envs 'custom_envs:TwoCosts' and 'custom_envs_TwoCosts' would share one folder"),
    ("name: p\n" + _GOOD.replace("env: TurtleBot3Nav-v0", 'env: "Turtle|Bot"') + "algorithms:\n  ppo: {}\n",
     "'Turtle|Bot' is not an environment id"),
])
def test_names_that_are_not_safe_as_folders_or_table_cells_are_refused_before_anything_is_written(tmp_path, capsys,
                                                                                                   doc, message):
    """Every name of an experiment file becomes a folder, a column or a table cell: a NUL byte,
    a newline, a separator of the tables, a name the sweep folder uses itself, two names that one
    folder would hold on a case-insensitive file system or after ':' becomes '_' are one line."""
    exp = tmp_path / "exp.yaml"
    exp.write_text(doc)
    code, err = call(["sweep", str(exp), "--out", str(tmp_path / "out"), "--workers", "1"], capsys)
    assert code == 2 and message in err and len(err.strip().splitlines()) == 1, err
    assert not (tmp_path / "out").exists()


def test_a_constraint_name_that_is_not_a_plain_name_is_refused(tmp_path, capsys, monkeypatch):
    monkeypatch.syspath_prepend(os.path.dirname(__file__))
    code, err = call(["train", "--env", "custom_envs:TwoCosts", "--env-options", "layout=badname", "cost_key=costs",
                      "--steps", "256", "--run-dir", str(tmp_path / "r"), "--no-progress"], capsys)
    assert code == 2 and "constraint 'push|x' is not a plain name" in err and "cost_names" in err, err
    assert not (tmp_path / "r").exists()
    code, err = call(["train", "--env", "custom_envs:TwoCosts", "--env-options", "cost_key=costs",
                      "cost_names=a b,c", "--steps", "256", "--run-dir", str(tmp_path / "r"), "--no-progress"], capsys)
    assert code == 2 and "'a b' is not a plain name" in err, err


def test_a_plain_name_round_trips_and_a_hand_made_folder_that_is_not_is_refused_by_plot(tmp_path, capsys):
    """An algorithm named with every character a plain name may hold is its folder, its cell in
    results.csv (read back by a CSV reader) and in the Markdown table; a folder made by hand
    whose name holds a table's separator is refused by plot in one line, not written as a
    broken table."""
    import csv

    exp = tmp_path / "exp.yaml"
    exp.write_text("name: p\n" + _GOOD + "algorithms:\n  Ppo.v2_a+b-1: {algo: ppo}\n")
    out = tmp_path / "out"
    code, _ = call(["sweep", str(exp), "--out", str(out), "--workers", "1", "--plot"], capsys)
    assert code == 0 and (out / "Ppo.v2_a+b-1" / "TurtleBot3Nav-v0" / "seed-0" / "progress.csv").exists()
    rows = list(csv.DictReader(open(out / "results.csv")))
    assert [r["algorithm"] for r in rows] == ["Ppo.v2_a+b-1"]
    assert "| Ppo.v2_a+b-1 |" in (out / "results.md").read_text()
    shutil.copytree(out / "Ppo.v2_a+b-1", out / "a|b")
    code, err = call(["plot", str(out)], capsys)
    assert code == 2 and "algorithm (the folder's name) 'a|b' cannot be a table cell" in err, err


def test_a_full_disk_at_a_checkpoint_or_a_tensorboard_write_is_one_line_and_the_run_resumes(finished_run, tmp_path,
                                                                                            capsys, monkeypatch):
    """A checkpoint is serialised in memory and written as bytes, so a full disk is our write's
    OSError (one line), not torch's zip writer's RuntimeError; the last good checkpoint stays and
    the run resumes. TensorBoard's writer thread keeps its failed write for the training thread,
    which reports it in one line; the thread's own traceback of the same error is not printed."""
    import builtins
    import errno

    from evosafe import checkpoint as ckpt

    class FullFile:
        def __init__(self, fh):
            self.fh, self.n = fh, 0

        def write(self, b):
            self.n += len(b)
            if self.n > 64:
                raise OSError(errno.ENOSPC, "No space left on device")
            return self.fh.write(b)

        def __getattr__(self, name):
            return getattr(self.fh, name)

        def __enter__(self):
            return self

        def __exit__(self, *exc):
            self.fh.close()

    run = fresh(finished_run, tmp_path)
    good = (run / "checkpoints" / "latest.pt").read_bytes()
    monkeypatch.setattr(ckpt, "open", lambda *a, **k: FullFile(builtins.open(*a, **k)), raising=False)
    code, err = call(["train", "--resume", str(run), "--steps", "1024", "--no-progress"], capsys)
    assert code == 2 and "No space left on device" in err and len(err.strip().splitlines()) == 1, err
    assert (run / "checkpoints" / "latest.pt").read_bytes() == good
    assert not [p for p in run.rglob("*") if ".tmp-" in p.name]
    monkeypatch.undo()
    assert call(["train", "--resume", str(run), "--steps", "1024", "--no-progress"], capsys)[0] == 0
    assert ckpt.load(str(run / "checkpoints" / "latest.pt"))["total_steps"] == 1024

    # TensorBoard in a process of its own, so that Python's own report of a thread's error (not
    # pytest's) is what would print the writer thread's traceback
    code = ("import errno, sys\n"
            "from tensorboard.summary.writer import record_writer\n"
            "def full(self, data):\n    raise OSError(errno.ENOSPC, 'No space left on device')\n"
            "record_writer.RecordWriter.write = full\n"
            "from evosafe.cli import main\n"
            "sys.exit(main(sys.argv[1:]))\n")
    tb_run = tmp_path / "tb-run"
    tiny_tb = [a if a != "false" else "true" for a in TINY]  # TINY with --tensorboard true
    r = subprocess.run([sys.executable, "-c", code, "train", "--steps", "512", "--run-dir", str(tb_run), "--no-progress",
                        *tiny_tb], capture_output=True, text=True, timeout=300)
    assert r.returncode == 2 and "cannot write TensorBoard events in" in r.stderr, r.stderr
    assert "No space left on device" in r.stderr and "Traceback" not in r.stderr, r.stderr
    assert len(r.stderr.strip().splitlines()) == 1, r.stderr


def test_a_second_ctrl_c_while_the_command_exits_is_quiet(tmp_path):
    """The first Ctrl-C is handled (one line, exit 130); a second one while the interpreter
    shuts down (here sent from an exit handler, where two quick Ctrl-C land) leaves at once with
    the same status instead of printing a KeyboardInterrupt traceback from the exit handlers."""
    code = ("import atexit, os, signal, sys, time\n"
            "def second_ctrl_c():\n    os.kill(os.getpid(), signal.SIGINT)\n    time.sleep(1)\n"
            "atexit.register(second_ctrl_c)\n"
            "import evosafe.trainer\n"
            "def interrupted(self, *a, **k):\n    raise KeyboardInterrupt\n"
            "evosafe.trainer.Trainer.train = interrupted\n"
            "from evosafe import cli\n"
            "sys.argv = ['evosafe', *sys.argv[1:]]\n"
            "cli.console()\n")
    r = subprocess.run([sys.executable, "-c", code, "train", "--run-dir", str(tmp_path / "r"), "--no-progress", *TINY],
                       capture_output=True, text=True, timeout=300)
    assert r.returncode == 130, (r.returncode, r.stderr)
    assert r.stderr.strip().splitlines() == ["evosafe: interrupted before the run's first checkpoint, so there is "
                                             "nothing to resume (start it again with --overwrite)"], r.stderr
