"""The Ray driver of `told sweep --ray ADDRESS` (run as `python -c <this> REQUEST.json`).

REQUEST.json: {"address": "local" | a Ray address, "cwd": dir, "jobs": [{"label", "argv", "log"}]}.
Each job is one Ray task needing one CPU that runs `argv` (a `told train` command) in `cwd`
with its output in `log`; the cluster's nodes must see `cwd` and the binary at the same paths
(a shared file system, or a single machine). Exits 1 when any run failed.
"""

import json
import subprocess
import sys
import time

import ray

req = json.load(open(sys.argv[1]))
if req["address"] == "local":
    ray.init(include_dashboard=False, log_to_driver=False)
else:
    ray.init(address=req["address"], log_to_driver=False)


@ray.remote(num_cpus=1)
def run(job, cwd):
    t0 = time.time()
    with open(job["log"], "ab") as log:
        rc = subprocess.run(job["argv"], cwd=cwd, stdin=subprocess.DEVNULL, stdout=log, stderr=subprocess.STDOUT).returncode
    return job["label"], rc, time.time() - t0


print(f"==> Ray: {len(req['jobs'])} runs on {ray.cluster_resources().get('CPU', 0):.0f} CPUs", file=sys.stderr, flush=True)
pending = [run.remote(job, req["cwd"]) for job in req["jobs"]]
failed = 0
n = 0
while pending:
    ready, pending = ray.wait(pending, num_returns=1)
    label, rc, secs = ray.get(ready[0])
    n += 1
    failed += rc != 0
    print(f"[{n}/{len(req['jobs'])}] {'done  ' if rc == 0 else 'FAILED'} {label} ({secs:.0f} s, on Ray)", file=sys.stderr, flush=True)
ray.shutdown()
sys.exit(1 if failed else 0)
