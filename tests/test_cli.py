"""The command line: exit codes and one-line errors, the preview video."""

import subprocess
import sys

import imageio.v2 as imageio
import pytest
import numpy as np

from evosafe.cli import main
from evosafe.envs.turtlebot3 import goal_seeking_action
from evosafe import make_env


def run(*args):
    return subprocess.run([sys.executable, "-m", "evosafe.cli", *args], capture_output=True, text=True)


@pytest.mark.slow
def test_user_errors_exit_2_with_one_line():
    for args in (["preview", "Nope-v0"], ["preview", "TurtleBot3Nav-v0", "--env-option", "n_beams=0"],
                 ["preview", "TurtleBot3Nav-v0", "--out", "x.txt"]):
        p = run(*args)
        assert p.returncode == 2, p.stderr
        lines = p.stderr.strip().splitlines()
        assert len(lines) == 1 and lines[0].startswith("evosafe: error:"), p.stderr


def test_preview_writes_a_gif(tmp_path, capsys):
    out = tmp_path / "ep.gif"
    assert main(["preview", "TurtleBot3Nav-v0", "--policy", "goal-seeking", "--steps", "12", "--out", str(out)]) == 0
    frames = imageio.mimread(out)
    assert len(frames) == 13 and frames[0].shape[:2] == (400, 400)
    assert "12 steps" in capsys.readouterr().out


def test_goal_seeking_controller_beats_random_actions():
    env = make_env("TurtleBot3Nav-v0", num_envs=64, seed=0, max_steps=300)
    obs, _ = env.reset()
    ret_ctrl = 0.0
    for _ in range(300):
        obs, r, *_ = env.step(goal_seeking_action(obs, env.config))
        ret_ctrl += r.mean()
    env.reset(seed=0)
    rng = np.random.default_rng(0)
    ret_rand = sum(env.step(rng.uniform(-1, 1, (64, 2)))[1].mean() for _ in range(300))
    assert ret_ctrl > ret_rand + 1.0


def test_version_is_kept_in_one_place(capsys):
    """`evosafe --version`, the package and its installed metadata agree (pyproject.toml reads
    the version from evosafe/_version.py)."""
    import importlib.metadata

    import evosafe
    from evosafe.cli import main

    with pytest.raises(SystemExit) as e:
        main(["--version"])
    assert e.value.code == 0
    assert capsys.readouterr().out.strip() == f"evosafe {evosafe.__version__}"
    assert importlib.metadata.version("evosafe") == evosafe.__version__


def test_an_allocation_failure_that_still_happens_is_one_line(monkeypatch, capsys):
    """numpy's MemoryError and torch's allocator RuntimeError end as one line, exit 2; any other
    RuntimeError is not disguised as one."""
    import evosafe.cli as cli_mod

    for exc in (MemoryError("Unable to allocate 106. TiB for an array with shape (1000000000000, 29)"),
                RuntimeError("[enforce fail at alloc_cpu.cpp:117] DefaultCPUAllocator: can't allocate memory: "
                             "you tried to allocate 7301120000 bytes.")):
        def boom(args, exc=exc):
            raise exc

        monkeypatch.setattr(cli_mod, "cmd_envs", boom)
        assert main(["envs"]) == 2
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and err[0].startswith("evosafe: error: out of memory (") and "lower steps_per_epoch" in err[0]

    def other(args):
        raise RuntimeError("a bug")

    monkeypatch.setattr(cli_mod, "cmd_envs", other)
    with pytest.raises(RuntimeError, match="a bug"):
        main(["envs"])


def test_a_wrong_path_is_refused_before_torch_is_imported(tmp_path):
    # importing torch was most of the answer to a mistyped path (8-12 s beside two training runs,
    # 2-4 s after): every command that reads a run, a folder or a file checks it first
    missing = str(tmp_path / "nope")
    code = ("import sys\nfrom evosafe.cli import main\n"
            f"for args in (['eval', {missing!r}], ['render', {missing!r}], ['export', {missing!r}],\n"
            f"             ['plot', {missing!r}], ['sweep', {missing + '.yaml'!r}], ['tune', {missing + '.yaml'!r}]):\n"
            "    print(main(args))\n"
            "print('torch' in sys.modules)")
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    assert r.stdout.splitlines() == ["2"] * 6 + ["False"], (r.stdout, r.stderr)
    assert len(r.stderr.strip().splitlines()) == 6 and all(line.startswith("evosafe: error:")
                                                           for line in r.stderr.strip().splitlines()), r.stderr


def test_a_short_run_says_it_trains_whole_epochs_and_why_it_has_no_episode_yet(tmp_path, capsys):
    from evosafe.cli import main

    assert main(["train", "--steps", "20000", "--run-dir", str(tmp_path / "r"), "--no-progress",
                 "--tensorboard", "false", "--num-envs", "4", "--steps-per-epoch", "8192"]) == 0
    out = capsys.readouterr().out
    assert "20000 steps (whole epochs: 2 x 8192 = 16384 steps)" in out and "EpRet " in out  # episodes of 1000 ended
    assert main(["train", "--steps", "8192", "--run-dir", str(tmp_path / "long"), "--no-progress", "--tensorboard",
                 "false", "--num-envs", "4", "--steps-per-epoch", "8192", "--env-options", "max_steps=5000"]) == 0
    out = capsys.readouterr().out
    assert "no episode finished yet (4 environments took 2048 steps each; an episode lasts up to 5000)" in out
    assert "EpRet nan" not in out


def test_an_option_given_twice_is_refused_in_one_line(tmp_path, capsys):
    """argparse keeps the last of two values without a word; evosafe refuses, naming the option
    (also in its --name=value spelling), before anything is written."""
    from evosafe.cli import main

    for argv, flag in ((["train", "--seed", "1", "--seed", "2", "--run-dir", str(tmp_path / "r")], "--seed"),
                       (["train", "--tensorboard", "false", "--tensorboard=true", "--run-dir", str(tmp_path / "r")],
                        "--tensorboard"),
                       (["eval", str(tmp_path), "--episodes", "2", "--episodes=3"], "--episodes"),
                       # an abbreviation is the option it abbreviates, as argparse reads it
                       (["train", "--see", "1", "--seed", "2", "--run-dir", str(tmp_path / "r")],
                        "--seed is given twice (as --see and --seed)"),
                       (["train", "--cost-limit", "-5", "--cost-lim=3", "--run-dir", str(tmp_path / "r")],
                        "--cost-limit is given twice (as --cost-limit and --cost-lim)")):
        with pytest.raises(SystemExit) as e:
            main(argv)
        err = capsys.readouterr().err
        said = flag if "given twice" in flag else f"{flag} is given twice"
        assert e.value.code == 2 and said in err and len(err.strip().splitlines()) == 1, err
    assert not (tmp_path / "r").exists()
