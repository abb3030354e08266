-- demcal store on PostgreSQL, schema 2: one Idempotency-Key namespace across jobs and campaigns
-- (see ../0002_idempotency_keys.sql). A PostgreSQL store starts at schema 1 empty, so there are
-- no older keys to carry over.

CREATE TABLE idempotency_keys (
    key          TEXT PRIMARY KEY,
    resource     TEXT NOT NULL CHECK (resource IN ('job', 'campaign')),
    resource_id  TEXT NOT NULL,
    request_hash TEXT NOT NULL,
    created_at   BIGINT NOT NULL
);
