"""Disk-full campaign: the store on a small tmpfs that fills up under a running experiment.

Results are posted until the disk is full (a filler file takes what is left); the writes
refused then must be a clear 507 (never a 500, never acknowledged), and once space is freed the
next result must be accepted. A restart then shows every acknowledged result on record. Needs
``mount -t tmpfs`` (root); elsewhere the campaign is skipped with a message.
"""

from __future__ import annotations

import subprocess
import time
from pathlib import Path

import httpx

from bench.chaos.kill9 import experiment_body
from bench.chaos.report import Campaign
from bench.chaos.server_process import NO_TOKEN, Served

DISK = "6m"
N = 4


def mount(place: Path) -> str | None:
    """Mount a small tmpfs at ``place``; None, or why it could not be."""
    place.mkdir(parents=True, exist_ok=True)
    done = subprocess.run(
        ["mount", "-t", "tmpfs", "-o", f"size={DISK}", "tmpfs", str(place)],
        capture_output=True,
        text=True,
        check=False,
    )
    return None if done.returncode == 0 else (done.stderr.strip() or "mount failed")


def fill(place: Path) -> Path:
    filler = place / "filler"
    with filler.open("wb") as f:
        try:
            while True:
                f.write(b"\0" * 65536)
                f.flush()
        except OSError:
            pass
    return filler


class Poster:
    """Lease and answer samples one at a time, keeping what the server acknowledged."""

    def __init__(self, url: str, eid: int) -> None:
        self.http = httpx.Client(base_url=url, timeout=10)
        self.eid = eid
        self.acked: dict[int, float] = {}
        self.statuses: list[int] = []

    def once(self) -> int:
        r = self.http.post(f"/api/experiments/{self.eid}/samples", json={"agent": "d", "count": 1})
        self.statuses.append(r.status_code)
        if r.status_code != 200 or not r.json()["samples"]:
            return r.status_code
        s = r.json()["samples"][0]
        ret = 1.0 + len(self.acked)
        a = self.http.post(f"/api/samples/{s['id']}/result", json={"return": ret})
        self.statuses.append(a.status_code)
        if a.status_code == 200:
            self.acked[s["id"]] = ret
        return a.status_code


def campaign(place: Path, budget_s: float) -> Campaign:
    served = Served(place / "full.sqlite3", env=NO_TOKEN)
    served.start()
    body = experiment_body(name="chaos disk", n_per_iteration=N, seed=3)
    eid = httpx.post(f"{served.url}/api/experiments", json=body, timeout=10).json()["id"]
    poster = Poster(served.url, eid)
    for _ in range(20):
        poster.once()
    filler = fill(place)
    refused = 0
    deadline = time.monotonic() + budget_s * 0.5
    while time.monotonic() < deadline and refused < 20:
        if poster.once() == 507:
            refused += 1
    filler.unlink()
    t_free = time.monotonic()
    while poster.once() != 200 and time.monotonic() - t_free < 30:
        time.sleep(0.05)
    recover = time.monotonic() - t_free
    served.stop()
    served.start()
    with httpx.Client(base_url=served.url, timeout=10) as http:
        lost = sum(
            1
            for sid, ret in poster.acked.items()
            if http.get(f"/api/samples/{sid}").json()["return"] != ret
        )
    served.stop()
    poster.http.close()
    errors = sum(1 for s in poster.statuses if s >= 500 and s != 507)
    seen = sorted(set(poster.statuses))
    note = f"{refused} writes refused with 507 while full; statuses seen {seen}"
    return Campaign("disk_full", len(poster.statuses), refused, errors, lost, recover, note)


def run(budget_s: float, workdir: Path) -> Campaign:
    place = workdir / "tmpfs"
    why = mount(place)
    if why is not None:
        print(f"disk_full     skipped: cannot mount a tmpfs here ({why})", flush=True)
        return Campaign("disk_full", 0, 0, 0, 0, None, note=f"skipped: {why}")
    try:
        return campaign(place, budget_s)
    finally:
        subprocess.run(["umount", "-l", str(place)], check=False, capture_output=True)
