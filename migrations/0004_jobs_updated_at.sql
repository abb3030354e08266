-- The dashboard's event feed asks every 300 ms for the jobs changed since a time
-- (store/listing.rs, `job_briefs_changed_since`); without this index each poll scans the table
-- (18.6 ms p50 at 10 000 jobs).
CREATE INDEX jobs_updated ON jobs (updated_at, seq);
