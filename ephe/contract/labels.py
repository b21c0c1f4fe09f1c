"""An experiment's labels: the rules for its tags and note, and the filters of the list.

Declared here so that the server's validation, the client and the command line agree on them
without a round trip.
"""

from __future__ import annotations

from typing import Final, Literal

#: a tag: letters, digits and ``_ . : / + -``, 1 to 32 characters (no quotes or spaces, so a
#: tag is found whole in the stored list and is safe in a query string)
TAG_PATTERN: Final = r"^[A-Za-z0-9_.:/+-]{1,32}$"
MAX_TAG_CHARS: Final = 32
MAX_TAGS: Final = 16
MAX_NOTE_CHARS: Final = 4000
#: experiments per page of ``GET /api/experiments`` at most
MAX_LIST_LIMIT: Final = 1000

#: which experiments the list shows: not archived (the default), only archived, or both
ArchivedFilter = Literal["exclude", "only", "include"]
ARCHIVED_FILTERS: Final[tuple[ArchivedFilter, ...]] = ("exclude", "only", "include")

#: the response headers of ``GET /api/experiments`` that carry its paging
TOTAL_HEADER: Final = "X-Total-Count"
NEXT_CURSOR_HEADER: Final = "X-Next-Cursor"
