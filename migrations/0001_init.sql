-- demcal store, schema 1. Timestamps are Unix epoch milliseconds (UTC); JSON columns hold
-- serde_json text. Every state change of a job is fenced on (id, lease_owner, attempt) by the
-- store code; the CHECK constraints below keep the states and stages closed sets.

CREATE TABLE campaigns (
    seq             INTEGER PRIMARY KEY AUTOINCREMENT,
    id              TEXT NOT NULL UNIQUE,
    name            TEXT NOT NULL,
    kind            TEXT NOT NULL,
    status          TEXT NOT NULL CHECK (status IN ('running', 'succeeded', 'failed', 'cancelled')),
    stage           TEXT NOT NULL CHECK (stage IN ('steepest', 'box_behnken', 'verification', 'done')),
    plan            TEXT NOT NULL,
    state           TEXT NOT NULL DEFAULT '{}',
    error           TEXT,
    idempotency_key TEXT UNIQUE,
    request_hash    TEXT NOT NULL,
    created_at      INTEGER NOT NULL,
    updated_at      INTEGER NOT NULL,
    finished_at     INTEGER
);

CREATE TABLE jobs (
    seq              INTEGER PRIMARY KEY AUTOINCREMENT,
    id               TEXT NOT NULL UNIQUE,
    kind             TEXT NOT NULL,
    spec             TEXT NOT NULL,
    input_hash       TEXT NOT NULL,
    status           TEXT NOT NULL CHECK (status IN ('queued', 'running', 'succeeded', 'failed', 'cancelled')),
    priority         INTEGER NOT NULL DEFAULT 0,
    progress         REAL NOT NULL DEFAULT 0,
    attempt          INTEGER NOT NULL DEFAULT 0,
    crash_count      INTEGER NOT NULL DEFAULT 0,
    lease_owner      TEXT,
    lease_expires_at INTEGER,
    cancel_requested INTEGER NOT NULL DEFAULT 0,
    idempotency_key  TEXT UNIQUE,
    request_hash     TEXT NOT NULL,
    campaign_id      TEXT REFERENCES campaigns (id),
    error            TEXT,
    created_at       INTEGER NOT NULL,
    started_at       INTEGER,
    finished_at      INTEGER,
    updated_at       INTEGER NOT NULL
);
CREATE INDEX jobs_claim ON jobs (status, priority DESC, seq);
CREATE INDEX jobs_campaign ON jobs (campaign_id);

-- One row per succeeded job, written in the transaction that marks the job succeeded.
CREATE TABLE runs (
    job_id         TEXT PRIMARY KEY REFERENCES jobs (id),
    result         TEXT NOT NULL,
    seed           INTEGER,
    input_hash     TEXT,
    engine_version TEXT,
    wall_time_s    REAL NOT NULL,
    created_at     INTEGER NOT NULL
);

-- The design points of a campaign: coded and actual factor settings, seed, and the responses once
-- the run's job has succeeded.
CREATE TABLE doe_runs (
    id          INTEGER PRIMARY KEY AUTOINCREMENT,
    campaign_id TEXT NOT NULL REFERENCES campaigns (id),
    stage       TEXT NOT NULL CHECK (stage IN ('steepest', 'box_behnken', 'verification')),
    run_order   INTEGER NOT NULL,
    label       TEXT NOT NULL,
    coded       TEXT NOT NULL,
    actual      TEXT NOT NULL,
    seed        INTEGER NOT NULL,
    job_id      TEXT NOT NULL REFERENCES jobs (id),
    responses   TEXT,
    UNIQUE (campaign_id, stage, run_order)
);

CREATE TABLE fits (
    id           INTEGER PRIMARY KEY AUTOINCREMENT,
    campaign_id  TEXT NOT NULL REFERENCES campaigns (id),
    response     TEXT NOT NULL,
    fit          TEXT NOT NULL,
    created_at   INTEGER NOT NULL,
    UNIQUE (campaign_id, response)
);

-- Versioned parameter sets; parent_id is the lineage (e.g. baseline -> extended by gap analysis).
CREATE TABLE parameter_sets (
    id          INTEGER PRIMARY KEY AUTOINCREMENT,
    name        TEXT NOT NULL,
    version     INTEGER NOT NULL,
    parent_id   INTEGER REFERENCES parameter_sets (id),
    source      TEXT NOT NULL,
    campaign_id TEXT REFERENCES campaigns (id),
    params      TEXT NOT NULL,
    note        TEXT,
    created_at  INTEGER NOT NULL,
    UNIQUE (name, version)
);

CREATE TABLE measurements (
    id         INTEGER PRIMARY KEY AUTOINCREMENT,
    experiment TEXT NOT NULL,
    quantity   TEXT NOT NULL,
    value      REAL NOT NULL,
    unit       TEXT NOT NULL,
    sd         REAL,
    n          INTEGER,
    condition  TEXT NOT NULL DEFAULT '{}',
    source     TEXT,
    created_at INTEGER NOT NULL
);
CREATE INDEX measurements_quantity ON measurements (experiment, quantity);

CREATE TABLE api_tokens (
    id         INTEGER PRIMARY KEY AUTOINCREMENT,
    name       TEXT NOT NULL,
    role       TEXT NOT NULL CHECK (role IN ('read', 'submit', 'admin')),
    token_hash TEXT NOT NULL UNIQUE,
    created_at INTEGER NOT NULL,
    revoked_at INTEGER
);
