"""A real two-node Ray cluster on this machine (a head and one worker node, one CPU each, token
authentication): the worker node's raylet is killed with SIGKILL while a run trains on it; the
sweep still ends with every run finished, and the resumed run's final weights equal those of an
uninterrupted run of the same options. The cluster is stopped whatever happens, and only it:
its processes carry a marker in their environment, and those are the ones ended (``ray stop``
would end every Ray on the machine). It tells the two nodes' raylets from the others by the ones
that appear while it starts them, so no other Ray may start meanwhile: the Ray tests share one
xdist group, which `make test` runs on one worker, one test after another (tests/conftest.py says
at what priority)."""

import os
import signal
import socket
import subprocess
import sys
import time

import pytest
import torch
import yaml

from evosafe import checkpoint as ckpt

pytest.importorskip("ray")
RAY = os.path.join(os.path.dirname(sys.executable), "ray")
TINY = {"num_envs": 4, "steps_per_epoch": 256, "batch_size": 64, "update_iters": 2, "tensorboard": False,
        "env_options": {"max_steps": 64}, "checkpoint_every": 1}


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def raylets() -> set:
    out = subprocess.run(["pgrep", "-f", "raylet/raylet"], capture_output=True, text=True).stdout
    return {int(p) for p in out.split()}


def stop_marked(marker: str) -> None:
    """SIGKILL every process whose environment holds ``marker`` (the test cluster's, and the runs
    its workers started), and nothing else."""
    needle = marker.encode()
    for pid in filter(str.isdigit, os.listdir("/proc")):
        try:
            with open(f"/proc/{pid}/environ", "rb") as fh:
                if needle in fh.read():
                    os.kill(int(pid), signal.SIGKILL)
        except (OSError, ProcessLookupError):
            pass


def forget_cluster(port: int) -> None:
    """Remove the address file `ray start --head` leaves, when it names our cluster: killed without
    `ray stop`, the cluster would otherwise stay this machine's "current" one for every later ray.init."""
    current = "/tmp/ray/ray_current_cluster"
    try:
        if open(current).read().strip().endswith(f":{port}"):
            os.remove(current)
    except OSError:
        pass


def rows(path) -> int:
    return max(0, len(path.read_text().splitlines()) - 1) if path.exists() else 0


@pytest.mark.slow
@pytest.mark.xdist_group("ray")  # make test runs the Ray tests one after another, on one worker
def test_a_lost_node_loses_no_run_and_its_retry_resumes_exactly(tmp_path):
    token = tmp_path / "token"
    token.write_text(os.urandom(16).hex())
    marker = f"EVOSAFE_TEST_CLUSTER={os.urandom(8).hex()}"
    env = {**os.environ, marker.split("=")[0]: marker.split("=")[1], "RAY_AUTH_MODE": "token",
           "RAY_AUTH_TOKEN_PATH": str(token),
           "RAY_health_check_period_ms": "1000", "RAY_health_check_timeout_ms": "1000",
           "RAY_health_check_failure_threshold": "5"}
    port = free_port()
    start = [RAY, "start", "--num-cpus", "1", "--node-ip-address", "127.0.0.1", "--disable-usage-stats"]
    before = raylets()
    try:
        subprocess.run([*start, "--head", "--port", str(port), "--include-dashboard", "false"], env=env, check=True,
                       capture_output=True, timeout=120)
        head = raylets() - before
        subprocess.run([*start, "--address", f"127.0.0.1:{port}"], env=env, check=True, capture_output=True,
                       timeout=120)
        (worker,) = raylets() - before - head
        spec = {"name": "lost_node", "env": "TurtleBot3Nav-v0", "seeds": [0, 1], "steps": 256 * 150, "common": TINY,
                "algorithms": {"ppo": {}}}
        (tmp_path / "e.yaml").write_text(yaml.safe_dump(spec))
        out = tmp_path / "out"
        sweep = subprocess.Popen([sys.executable, "-m", "evosafe.cli", "sweep", str(tmp_path / "e.yaml"), "--out",
                                  str(out), "--backend", "ray", "--address", f"127.0.0.1:{port}", "--cpus-per-run", "1"],
                                 env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        progress = [out / "ppo" / "TurtleBot3Nav-v0" / f"seed-{s}" / "progress.csv" for s in (0, 1)]
        deadline = time.time() + 600  # generous: on a loaded machine a Ray worker can take minutes to start
        while time.time() < deadline and min(rows(p) for p in progress) < 3:
            time.sleep(0.2)
        epochs = [rows(p) for p in progress]
        assert min(epochs) >= 3 and max(epochs) < 150, f"runs did not overlap (epochs written: {epochs})"
        os.kill(worker, signal.SIGKILL)  # the worker node dies while one of the two runs trains on it
        stdout, stderr = sweep.communicate(timeout=900)
        assert sweep.returncode == 0, stdout + stderr
        assert "state-dump" not in stdout + stderr and len(stdout.splitlines()) <= 6, stdout  # the sweep's own lines
        assert "1 done, 1 resumed, 0 skipped (finished before), 0 failed" in stdout, stdout
        logs = {s: (out / "logs" / "ppo" / "TurtleBot3Nav-v0" / f"seed-{s}.log").read_text() for s in (0, 1)}
        (lost,) = [s for s, text in logs.items() if "== attempt (resume)" in text]
        assert logs[lost].count("== attempt") == 2  # the first attempt, then Ray's retry, which resumed
    finally:
        stop_marked(marker)
        forget_cluster(port)
    reference = tmp_path / "reference"
    r = subprocess.run([sys.executable, "-m", "evosafe.cli", "train", "--no-progress", "--config",
                        str(out / "configs" / "ppo" / "TurtleBot3Nav-v0" / f"seed-{lost}.yaml"), "--run-dir",
                        str(reference)], capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    resumed = ckpt.load(ckpt.checkpoint_path(str(out / "ppo" / "TurtleBot3Nav-v0" / f"seed-{lost}")))
    uninterrupted = ckpt.load(ckpt.checkpoint_path(str(reference)))
    assert resumed["finished"] and resumed["total_steps"] == uninterrupted["total_steps"] == 256 * 150
    for name, w in uninterrupted["agent"].items():
        assert torch.equal(resumed["agent"][name], w), name
