-- demcal store, schema 2: one Idempotency-Key namespace across jobs and campaigns.
-- Before, each table had its own UNIQUE idempotency_key, so one key could create a job and a
-- campaign. Every key now has one row here naming the resource it created; the submission
-- inserts it in the same transaction as the resource, so a key creates exactly one resource.
-- The per-table columns stay (and stay UNIQUE) for the rows' own history.

CREATE TABLE idempotency_keys (
    key          TEXT PRIMARY KEY,
    resource     TEXT NOT NULL CHECK (resource IN ('job', 'campaign')),
    resource_id  TEXT NOT NULL,
    request_hash TEXT NOT NULL,
    created_at   INTEGER NOT NULL
);

-- Existing keys: the first resource a key created keeps it (a key that schema 1 let create both a
-- job and a campaign keeps the older one; the newer row is unchanged, only no longer reachable
-- through the key).
INSERT OR IGNORE INTO idempotency_keys (key, resource, resource_id, request_hash, created_at)
SELECT key, resource, resource_id, request_hash, created_at FROM (
    SELECT idempotency_key AS key, 'job' AS resource, id AS resource_id, request_hash, created_at, seq
      FROM jobs WHERE idempotency_key IS NOT NULL
    UNION ALL
    SELECT idempotency_key, 'campaign', id, request_hash, created_at, seq
      FROM campaigns WHERE idempotency_key IS NOT NULL
) ORDER BY created_at, resource DESC, seq;
