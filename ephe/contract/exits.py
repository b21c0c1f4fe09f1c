"""The exit statuses of ``ephe-server``, ``ephe-agent`` and ``ephe-dashboard``, declared once.

A script that drives the lab tells from the status alone whether to fix its command line, its
request, or the network; ``docs/cli.md`` lists them.
"""

from __future__ import annotations

#: the command did what it was asked
EXIT_OK = 0
#: it failed for another reason (a damaged store, a robot that cannot be opened, a crash)
EXIT_FAILED = 1
#: the command line or the environment is wrong (argparse's own status for a usage error)
EXIT_USAGE = 2
#: the server answered, and refused the request (a 4xx answer: fix the request, not the network)
EXIT_REFUSED = 3
#: no server answered within the retry budget (wrong URL, server down, network cut)
EXIT_UNREACHABLE = 4

EXIT_CODES: dict[int, str] = {
    EXIT_OK: "ok",
    EXIT_FAILED: "failed",
    EXIT_USAGE: "usage",
    EXIT_REFUSED: "refused",
    EXIT_UNREACHABLE: "unreachable",
}
