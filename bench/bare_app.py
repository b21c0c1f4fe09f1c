"""The reference for the learner's HTTP cost: two bare FastAPI routes that do no work.

    python -m bench.bare_app --port 8123

Each route parses a small JSON body with a pydantic model and answers JSON of the size of the
learner's answer: ``POST /api/experiments/{id}/samples`` a lease of ``count`` samples of θ
(7 parameters), ``POST /api/samples/{id}/result`` a result's acknowledgement. No store, no
writer, no door: what a minimal FastAPI service under the same uvicorn costs per request.
``bench.server_load`` starts it in the same run as ``ephe-server`` and drives both with the
same clients, so the learner's rate is reported beside this one (issue 13: at least 80% of it).
"""

from __future__ import annotations

import argparse
import itertools
import sys

from fastapi import FastAPI
from pydantic import BaseModel, Field

THETA = [0.123456789012345] * 7
STORE_ID = "0" * 32


class LeaseBody(BaseModel):
    count: int = Field(1, ge=1, le=10_000)
    agent: str = Field("", max_length=200)
    wait: float = Field(0.0, ge=0, le=60)


class ResultBody(BaseModel):
    ret: float = Field(alias="return")
    agent: str | None = None


def create_app() -> FastAPI:
    app = FastAPI(title="bare reference")
    ids = itertools.count(1)

    @app.get("/healthz")
    async def healthz() -> dict[str, str]:
        return {"status": "ok"}

    @app.post("/api/experiments/{experiment_id}/samples")
    async def lease(experiment_id: int, body: LeaseBody) -> dict[str, object]:
        samples = [
            {
                "id": next(ids),
                "theta": THETA,
                "iteration": 0,
                "index": i,
                "lease_expires_at": 1.7e9,
                "experiment_id": experiment_id,
                "store_id": STORE_ID,
            }
            for i in range(body.count)
        ]
        return {
            "experiment_id": experiment_id,
            "iteration": 0,
            "status": "running",
            "next": "work",
            "retry_after": None,
            "store_id": STORE_ID,
            "samples": samples,
        }

    @app.post("/api/samples/{sample_id}/result")
    async def result(sample_id: int, body: ResultBody) -> dict[str, object]:
        return {
            "sample_id": sample_id,
            "experiment_id": 1,
            "iteration": 0,
            "return": body.ret,
            "accepted": True,
            "completed_iteration": False,
        }

    return app


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument("--port", type=int, required=True)
    args = ap.parse_args(argv)
    import uvicorn

    # uvicorn's defaults, as ephe-server gets them: httptools and uvloop when installed
    uvicorn.run(
        create_app(), host="127.0.0.1", port=args.port, log_level="warning", access_log=False
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
