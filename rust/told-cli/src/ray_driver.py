"""The Ray driver of `told sweep --ray ADDRESS` (run as `python -c <this> REQUEST.json`).

REQUEST.json: {"address": "local" | a Ray address, "cwd": dir, "device": "cpu" | "cuda" | "auto",
"jobs": [{"label", "argv", "log", "gpu_share"}]}. Each job is one Ray task needing one CPU that
runs `argv` (a `told train` command) in `cwd` with its output in `log`; the cluster's nodes must
see `cwd` and the binary at the same paths (a shared file system, or a single machine, or the
same `pip install` on each). On GPUs (`cuda`, or `auto` when the cluster has any) each task also
asks for `gpu_share` of a GPU (fractional: 1/runs_per_gpu, so Ray packs several runs on one) and
runs with `--device cuda`: Ray sets CUDA_VISIBLE_DEVICES to the GPU it gave the task. Exits 1
when any run failed, 2 when `cuda` was asked of a cluster without GPUs.

`told sweep` starts the driver in a process group of its own (so that a signal to the sweep's
group does not reach a local Ray instance's processes before the runs have stopped) and
forwards SIGINT, SIGTERM and SIGHUP to it as SIGTERM. Stopped so, the driver cancels the queued tasks and asks each
started run to stop as `told train` stops on SIGTERM: it finishes the episode in progress and
checkpoints, so a later `told sweep` resumes it where it was. The driver waits for that, shuts
Ray down and exits 130; a second signal shuts Ray down at once and exits 131 (the runs then
resume from their last periodic checkpoints). The same stop happens when the sweep itself is
gone (killed by a signal it cannot catch): the driver checks for its parent every second. A task
Ray loses (its worker or node died) fails that run alone.
"""

import json
import os
import signal
import subprocess
import sys
import time

import ray


def _stop(signum, frame):
    raise KeyboardInterrupt


def _take_signals():
    """SIGTERM and SIGHUP as SIGINT: a KeyboardInterrupt."""
    for sig in (signal.SIGTERM, signal.SIGHUP):
        signal.signal(sig, _stop)


# From the start, so that even a signal during ray.init ends in ray.shutdown (ray.init's exit
# handler) rather than in orphaned Ray processes; and again after ray.init, which installs a
# SIGTERM handler of its own that ends the driver at once.
_take_signals()
req = json.load(open(sys.argv[1]))
if req["address"] == "local":
    ray.init(include_dashboard=False, log_to_driver=False)
else:
    ray.init(address=req["address"], log_to_driver=False)
_take_signals()


@ray.remote(num_cpus=1)
def run(job, cwd):
    t0 = time.time()
    node = ray.get_runtime_context().get_node_id()
    with open(job["log"], "ab") as log:
        p = subprocess.Popen(job["argv"], cwd=cwd, stdin=subprocess.DEVNULL, stdout=log, stderr=subprocess.STDOUT)
        try:
            # Short waits: ray.cancel's KeyboardInterrupt is raised between Python bytecodes,
            # never inside one blocking wait for the child.
            while (rc := p.poll()) is None:
                time.sleep(0.2)
        except KeyboardInterrupt:
            # ray.cancel of a started task (the driver was stopped): the run checkpoints and stops.
            p.send_signal(signal.SIGTERM)
            rc = p.wait()
    return job["label"], rc, time.time() - t0, node


class _ParentGone(KeyboardInterrupt):
    """The sweep that started the driver is gone (killed without a chance to forward a signal):
    the runs are stopped as on SIGTERM rather than left training unwatched."""


parent = os.getppid()
labels = {}
pending = []
failed = 0
n = 0
try:
    resources = ray.cluster_resources()
    device = req.get("device", "cpu")
    on_gpu = device == "cuda" or (device == "auto" and resources.get("GPU", 0) > 0)
    if device == "cuda" and resources.get("GPU", 0) == 0:
        print("told sweep --ray --device cuda: the Ray cluster has no GPUs; use --device cpu or auto", file=sys.stderr)
        ray.shutdown()
        sys.exit(2)
    where = f"{resources.get('GPU', 0):.0f} GPUs" if on_gpu else f"{resources.get('CPU', 0):.0f} CPUs"
    print(f"==> Ray: {len(req['jobs'])} runs on {where}", file=sys.stderr, flush=True)
    for job in req["jobs"]:
        if on_gpu:
            job = {**job, "argv": job["argv"] + ["--device", "cuda"]}
            ref = run.options(num_gpus=float(job["gpu_share"])).remote(job, req["cwd"])
        else:
            ref = run.remote(job, req["cwd"])
        labels[ref] = job["label"]
        pending.append(ref)
    while pending:
        if os.getppid() != parent:
            raise _ParentGone
        ready, pending = ray.wait(pending, num_returns=1, timeout=1.0)
        if not ready:
            continue
        n += 1
        try:
            label, rc, secs, node = ray.get(ready[0])
            how = f"{secs:.0f} s, on Ray node {node[:12]}"
        except ray.exceptions.RayError as e:
            # A task Ray lost (its worker or node died, out of memory): that run alone failed.
            label, rc, how = labels[ready[0]], -1, f"Ray: {type(e).__name__}"
        failed += rc != 0
        print(f"[{n}/{len(req['jobs'])}] {'done  ' if rc == 0 else 'FAILED'} {label} ({how})", file=sys.stderr, flush=True)
except KeyboardInterrupt as stop:
    why = "the sweep that started this driver is gone" if isinstance(stop, _ParentGone) else "stopping"
    print(f"==> Ray: {why}: the started runs finish their episode and checkpoint (a later told sweep resumes them; "
          "interrupt again to stop at once)", file=sys.stderr, flush=True)
    try:
        for ref in pending:
            ray.cancel(ref)
        for ref in pending:
            try:
                ray.get(ref)
            except ray.exceptions.RayError:
                pass
    except KeyboardInterrupt:
        print("==> Ray: stopped at once (the runs resume from their last checkpoints)", file=sys.stderr, flush=True)
        ray.shutdown()
        sys.exit(131)
    ray.shutdown()
    sys.exit(130)
ray.shutdown()
sys.exit(1 if failed else 0)
