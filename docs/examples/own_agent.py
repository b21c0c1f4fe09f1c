"""A complete ephe-lab agent for any robot, with only the standard library:
``python own_agent.py http://127.0.0.1:8000 EXPERIMENT_ID``. Replace run_episode() with your
robot: it gets the gains θ and returns R(h)."""

import json
import sys
import time
import urllib.request


def call(url, body=None):
    data = None if body is None else json.dumps(body).encode()
    req = urllib.request.Request(url, data, {"Content-Type": "application/json"})
    with urllib.request.urlopen(req, timeout=60) as r:
        return json.loads(r.read())


def run_episode(theta):
    """Your robot here. This stand-in rewards gains near 1 (a positive return, 0 < R ≤ 100)."""
    return 100.0 / (1.0 + sum((t - 1.0) ** 2 for t in theta))


def main(server, experiment):
    while True:
        samples = f"{server}/api/experiments/{experiment}/samples"
        lease = call(samples, {"count": 1, "agent": "my-robot", "wait": 10})
        if lease["next"] == "stop":
            return
        for sample in lease["samples"]:
            ret = run_episode(sample["theta"])
            call(f"{server}/api/samples/{sample['id']}/result", {"return": ret})
        if lease["next"] == "wait":
            time.sleep(lease["retry_after"])


if __name__ == "__main__":
    main(sys.argv[1].rstrip("/"), int(sys.argv[2]))
