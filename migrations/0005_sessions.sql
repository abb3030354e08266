-- Dashboard logins (issue 29): the login cookie carries a random session id, never the bearer
-- token. Only the SHA-256 of the id is stored; a session ends at expires_at, at logout, or when
-- its token is revoked (the role is read through the token row).
CREATE TABLE sessions (
    id_hash    TEXT PRIMARY KEY,
    token_id   INTEGER NOT NULL REFERENCES api_tokens (id),
    created_at INTEGER NOT NULL,
    expires_at INTEGER NOT NULL
);
CREATE INDEX sessions_expiry ON sessions (expires_at);
