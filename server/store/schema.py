"""The schema: migrations, each applied in one transaction together with its own record.

A migration is history: once released it never changes (a later one alters what it made), so
every file, whatever version it was created at, ends at the same schema. ``schema_migrations``
records what was applied; a crash mid-migration leaves the file at the previous version.
"""

from __future__ import annotations

import time

from server.store.faults import Connection

MIGRATIONS: tuple[tuple[int, str, str], ...] = (
    (
        1,
        "experiments, samples, updates, rejected results",
        """
        CREATE TABLE experiments (
            id INTEGER PRIMARY KEY,
            name TEXT NOT NULL,
            task TEXT NOT NULL,
            method TEXT NOT NULL,
            param_names TEXT NOT NULL,
            eta0 TEXT NOT NULL,
            sigma0 TEXT NOT NULL,
            n_per_iteration INTEGER NOT NULL,
            options TEXT NOT NULL,
            max_iterations INTEGER,
            seed INTEGER NOT NULL,
            bounds TEXT,
            lease_seconds REAL NOT NULL,
            status TEXT NOT NULL CHECK (status IN ('running', 'paused', 'finished')),
            iteration INTEGER NOT NULL,
            state TEXT NOT NULL,
            rng_state TEXT NOT NULL,
            created_at REAL NOT NULL,
            updated_at REAL NOT NULL
        );
        CREATE TABLE samples (
            id INTEGER PRIMARY KEY,
            experiment_id INTEGER NOT NULL REFERENCES experiments (id),
            iteration INTEGER NOT NULL,
            idx INTEGER NOT NULL,
            theta TEXT NOT NULL,
            lease_agent TEXT,
            leased_at REAL,
            lease_expires_at REAL,
            lease_count INTEGER NOT NULL DEFAULT 0,
            return REAL,
            agent TEXT,
            metrics TEXT,
            trajectory TEXT,
            answered_at REAL,
            completed_iteration INTEGER NOT NULL DEFAULT 0,
            UNIQUE (experiment_id, iteration, idx)
        );
        CREATE INDEX samples_by_iteration ON samples (experiment_id, iteration, return);
        CREATE TABLE updates (
            experiment_id INTEGER NOT NULL REFERENCES experiments (id),
            iteration INTEGER NOT NULL,
            returns TEXT NOT NULL,
            mean REAL NOT NULL,
            sd REAL NOT NULL,
            se REAL NOT NULL,
            discarded INTEGER NOT NULL,
            baseline REAL,
            eta TEXT NOT NULL,
            sigma TEXT NOT NULL,
            weights TEXT NOT NULL,
            note TEXT,
            finished_at REAL NOT NULL,
            PRIMARY KEY (experiment_id, iteration)
        );
        CREATE TABLE rejected_results (
            id INTEGER PRIMARY KEY,
            sample_id INTEGER NOT NULL,
            experiment_id INTEGER NOT NULL,
            iteration INTEGER NOT NULL,
            agent TEXT,
            return REAL NOT NULL,
            reason TEXT NOT NULL,
            metrics TEXT,
            received_at REAL NOT NULL
        );
        CREATE INDEX rejected_by_experiment ON rejected_results (experiment_id, id);
        """,
    ),
    (
        2,
        "the store's identity",
        # store_id: made once, when the file gets this schema, and never changed. Leases carry
        # it, so a result leased from another file (a replaced or another lab's database,
        # whose sample ids start at 1 again) can be told apart and refused.
        """
        CREATE TABLE store_info (key TEXT PRIMARY KEY, value TEXT NOT NULL);
        INSERT INTO store_info (key, value) VALUES ('store_id', lower(hex(randomblob(16))));
        """,
    ),
    (
        3,
        "episodes per θ (multi-start evaluation)",
        # every experiment made before ran one episode per θ
        """
        ALTER TABLE experiments ADD COLUMN episodes_per_theta INTEGER NOT NULL DEFAULT 1
            CHECK (episodes_per_theta >= 1);
        """,
    ),
    (
        4,
        "experiment labels (tags, note) and archiving",
        # tags: a JSON array of short strings; note: free text; archived_at: when the
        # experiment was archived (NULL: it is not), kept apart from status, so that
        # unarchiving gives back the status it had. Experiments made before have neither.
        """
        ALTER TABLE experiments ADD COLUMN tags TEXT NOT NULL DEFAULT '[]';
        ALTER TABLE experiments ADD COLUMN note TEXT NOT NULL DEFAULT '';
        ALTER TABLE experiments ADD COLUMN archived_at REAL;
        CREATE INDEX experiments_by_archived ON experiments (archived_at, id);
        """,
    ),
    (
        5,
        "idempotency keys",
        # The first answer to a request sent with an Idempotency-Key (creating an experiment,
        # leasing samples), written in the transaction of what that request made, so that a
        # repeat of it is answered the same and makes nothing new. route: the method and path;
        # fingerprint: a digest of the route and the validated body (the same key with another
        # body is refused). Records older than server.idempotency.KEEP_SECONDS are pruned.
        """
        CREATE TABLE idempotency (
            key TEXT PRIMARY KEY,
            route TEXT NOT NULL,
            fingerprint TEXT NOT NULL,
            status INTEGER NOT NULL,
            answer TEXT NOT NULL,
            created_at REAL NOT NULL
        );
        CREATE INDEX idempotency_by_age ON idempotency (created_at);
        """,
    ),
)


def apply_migrations(conn: Connection, migrations: tuple[tuple[int, str, str], ...]) -> list[int]:
    """Apply the migrations this file lacks, each with its record; return their versions."""
    conn.execute(
        "CREATE TABLE IF NOT EXISTS schema_migrations ("
        "version INTEGER PRIMARY KEY, name TEXT NOT NULL, applied_at REAL NOT NULL)"
    )
    done = {r[0] for r in conn.execute("SELECT version FROM schema_migrations")}
    applied: list[int] = []
    for version, name, sql in migrations:
        if version in done:
            continue
        conn.execute("BEGIN IMMEDIATE")
        try:
            for statement in sql.split(";"):
                if statement.strip():
                    conn.execute(statement)
            conn.execute(
                "INSERT INTO schema_migrations (version, name, applied_at) VALUES (?, ?, ?)",
                (version, name, time.time()),
            )
        except BaseException:
            conn.execute("ROLLBACK")
            raise
        conn.execute("COMMIT")
        applied.append(version)
    return applied
