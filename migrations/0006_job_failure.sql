-- demcal store, schema 6: why a job failed, as a typed JSON value (`store::JobFailure`), e.g.
-- {"kind": "no_heap", "seed": 7, "causes": "standing column"}, beside the human-readable error;
-- campaigns act on it instead of matching the error text.
ALTER TABLE jobs ADD COLUMN failure TEXT;
