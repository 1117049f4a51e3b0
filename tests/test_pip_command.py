"""The `told` command a pip install gives (the console script lightzero_adapter.cli, running the
Rust command line inside the extension module): the binary's behaviour, and sweeps whose runs it
starts itself, on the local pool and on a Ray cluster of two nodes (a head and a worker started
as separate processes on this machine), the runs landing on both."""

from __future__ import annotations

import json
import os
import re
import shutil
import socket
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import pytest

SCRIPT = Path(sys.prefix) / "bin" / "told"  # what pip (or maturin develop) installs
BINARY = shutil.which("told")
pytestmark = pytest.mark.skipif(not SCRIPT.is_file(), reason=f"no told console script in {SCRIPT.parent} (pip install . or scripts/bootstrap.sh)")

SPEC = """
name = "pip"
[run]
algos = ["random"]
tasks = ["CartPole-v1"]
seeds = [0, 1]
steps = {steps}
eval_every = 100
eval_episodes = 2
out = "runs"
"""


def run(args: list[str], cwd: Path, env: dict | None = None, timeout: int = 600) -> subprocess.CompletedProcess:
    return subprocess.run(args, cwd=cwd, capture_output=True, text=True, timeout=timeout, env=env)


def test_the_console_script_is_the_command_line(tmp_path: Path) -> None:
    assert SCRIPT.read_text().startswith("#!"), "a Python console script, not the binary"
    v = run([str(SCRIPT), "--version"], tmp_path)
    assert v.returncode == 0 and v.stdout.strip() == "told 0.1.0", v
    bad = run([str(SCRIPT), "trainn"], tmp_path)
    assert bad.returncode == 2 and "a similar subcommand exists: 'train'" in bad.stderr
    err = run([str(SCRIPT), "train", "--algo", "random", "--env", "CartPole-v9", "--steps", "10"], tmp_path)
    assert err.returncode == 1 and "unknown env id 'CartPole-v9'" in err.stderr
    out = run([str(SCRIPT), "train", "--algo", "random", "--env", "CartPole-v1", "--seed", "4", "--steps", "200",
               "--eval-every", "100", "--eval-episodes", "2", "--out", "a", "--quiet"], tmp_path)
    assert out.returncode == 0, out.stderr
    if BINARY:  # the same run as the binary's, number for number
        ref = run([BINARY, "train", "--algo", "random", "--env", "CartPole-v1", "--seed", "4", "--steps", "200",
                   "--eval-every", "100", "--eval-episodes", "2", "--out", "b", "--quiet"], tmp_path)
        assert ref.returncode == 0, ref.stderr
        # eval.csv without its wall-time column (the eighth)
        strip = lambda p: [",".join(f for i, f in enumerate(r.split(",")) if i != 7) for r in (tmp_path / p / "eval.csv").read_text().splitlines()]  # noqa: E731
        assert strip("a") == strip("b")


def test_a_sweep_through_the_console_script_starts_its_runs_with_it(tmp_path: Path) -> None:
    (tmp_path / "s.toml").write_text(SPEC.format(steps=100))
    env = {k: v for k, v in os.environ.items() if k not in ("TOLD_EXE", "TOLD_PYTHON")}
    out = run([str(SCRIPT), "sweep", "s.toml", "--jobs", "2"], tmp_path, env=env)
    assert out.returncode == 0, out.stderr
    for seed in (0, 1):
        head = json.loads((tmp_path / f"runs/default/seed_{seed}/run.json").read_text())
        assert head["status"] == "complete"
        # started through TOLD_EXE, the script (the recorded command line is the process's: python, the script, ...)
        assert str(SCRIPT) in head["command"][:2] and head["command"][head["command"].index(str(SCRIPT)) + 1] == "train", head["command"]


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def test_a_ray_sweep_lands_on_both_nodes_of_a_two_node_cluster(tmp_path: Path) -> None:
    ray = Path(sys.prefix) / "bin" / "ray"
    if not ray.is_file():
        pytest.skip("ray is not installed (pip install .[ray])")
    port = _free_port()
    # a local two-node test cluster: no token, and a short session folder (Ray's sockets need paths under 108 bytes)
    env = {**os.environ, "RAY_USAGE_STATS_ENABLED": "0", "RAY_AUTH_MODE": "disabled"}
    address = f"127.0.0.1:{port}"
    temp = tempfile.mkdtemp(prefix="ray", dir="/tmp")
    head = run([str(ray), "start", "--head", "--port", str(port), "--num-cpus", "1", "--include-dashboard", "false",
                "--node-ip-address", "127.0.0.1", "--temp-dir", temp], tmp_path, env=env, timeout=300)
    try:
        assert head.returncode == 0, head.stdout + head.stderr
        worker = run([str(ray), "start", "--address", address, "--num-cpus", "1", "--node-ip-address", "127.0.0.1"],
                     tmp_path, env=env, timeout=300)
        assert worker.returncode == 0, worker.stdout + worker.stderr
        (tmp_path / "s.toml").write_text(SPEC.format(steps=2000))  # long enough that both run at once
        out = run([str(SCRIPT), "sweep", "s.toml", "--ray", address], tmp_path, env=env, timeout=600)
        assert out.returncode == 0, out.stdout + out.stderr
        nodes = re.findall(r"done   pip/default/seed_\d \(\d+ s, on Ray node (\w+)\)", out.stderr)
        assert len(nodes) == 2 and nodes[0] != nodes[1], out.stderr  # one run on each node (one CPU each)
        for seed in (0, 1):
            assert json.loads((tmp_path / f"runs/default/seed_{seed}/run.json").read_text())["status"] == "complete"
    finally:
        subprocess.run([str(ray), "stop", "--force"], capture_output=True, timeout=120, env=env)
        time.sleep(1)
        shutil.rmtree(temp, ignore_errors=True)
