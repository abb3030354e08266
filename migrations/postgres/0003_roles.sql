-- demcal store on PostgreSQL, schema 3: role leases (see ../0003_roles.sql) and the LISTEN/NOTIFY
-- wake-ups of a fleet of workers. The notifications are only hints — every listener also polls —
-- so a lost one costs latency, never correctness.

CREATE TABLE role_leases (
    role       TEXT PRIMARY KEY,
    owner      TEXT NOT NULL,
    expires_at BIGINT NOT NULL
);

-- `demcal_jobs`: a job became claimable (inserted, or requeued after a lost lease). PostgreSQL
-- folds identical notifications of one transaction into one, so a campaign stage of 25 jobs wakes
-- the workers once.
CREATE FUNCTION demcal_notify_queued() RETURNS trigger LANGUAGE plpgsql AS $$
BEGIN
    PERFORM pg_notify('demcal_jobs', '');
    RETURN NULL;
END $$;

CREATE TRIGGER jobs_queued_insert AFTER INSERT ON jobs
    FOR EACH ROW WHEN (NEW.status = 'queued') EXECUTE FUNCTION demcal_notify_queued();
CREATE TRIGGER jobs_queued_update AFTER UPDATE OF status ON jobs
    FOR EACH ROW WHEN (NEW.status = 'queued' AND OLD.status <> 'queued') EXECUTE FUNCTION demcal_notify_queued();

-- `demcal_cancel`, payload the job id: a running job was asked to stop; its worker, on whichever
-- machine, sets the job's cancel flag at once instead of at its next heartbeat.
CREATE FUNCTION demcal_notify_cancel() RETURNS trigger LANGUAGE plpgsql AS $$
BEGIN
    PERFORM pg_notify('demcal_cancel', NEW.id);
    RETURN NULL;
END $$;

CREATE TRIGGER jobs_cancel_requested AFTER UPDATE OF cancel_requested ON jobs
    FOR EACH ROW WHEN (NEW.cancel_requested = 1 AND OLD.cancel_requested = 0 AND NEW.status = 'running')
    EXECUTE FUNCTION demcal_notify_cancel();

-- `demcal_campaigns`: a campaign's job finished, so its stage may be complete.
CREATE FUNCTION demcal_notify_campaign() RETURNS trigger LANGUAGE plpgsql AS $$
BEGIN
    PERFORM pg_notify('demcal_campaigns', NEW.campaign_id);
    RETURN NULL;
END $$;

CREATE TRIGGER jobs_campaign_finished AFTER UPDATE OF status ON jobs
    FOR EACH ROW WHEN (NEW.campaign_id IS NOT NULL AND NEW.status IN ('succeeded', 'failed', 'cancelled')
                       AND OLD.status NOT IN ('succeeded', 'failed', 'cancelled'))
    EXECUTE FUNCTION demcal_notify_campaign();
