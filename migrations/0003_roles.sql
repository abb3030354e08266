-- demcal store, schema 3: named leases on roles that exactly one process may hold at a time
-- (the campaign driver). A holder renews `expires_at`; when it stops renewing (crash), another
-- process takes the role once the lease has expired.

CREATE TABLE role_leases (
    role       TEXT PRIMARY KEY,
    owner      TEXT NOT NULL,
    expires_at INTEGER NOT NULL
);
