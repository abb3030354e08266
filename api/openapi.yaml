openapi: 3.1.0
info:
  title: demcal job server
  version: 0.1.0
  summary: Virtual lab tests, DOE calibration campaigns and their stored results.
  description: |
    A long-lived service that runs demcal's virtual experiments (angle of repose, film tensile test,
    soil-film mixture repose, free scenes) as queued jobs on a dedicated worker pool, and whole
    calibration campaigns (steepest path -> Box-Behnken design -> quadratic fit with ANOVA ->
    desirability optimum -> verification replicates) that expand into such jobs. Everything is
    stored in SQLite and survives restarts.

    Access: once an API token exists (or `auth.required = true`), every `/api` call needs
    `Authorization: Bearer <token>` of a sufficient role: `read` for GET, `submit` for POST and
    DELETE of jobs, campaigns, parameter sets and measurements, `admin` for `/api/v1/tokens`.
    `/health` is open; `/metrics` too until tokens are on (then it needs `read`, unless
    `auth.metrics_need_token = false`). The first token is created with `demcal token create`
    (or with `auth.bootstrap_secret` as bearer token); no anonymous HTTP caller can create it.

    Cross-site: request bodies must be `application/json` (submissions: or `application/toml`),
    else 415; a state-changing request whose `Origin` or `Sec-Fetch-Site` names another origin is
    403 unless it carries a bearer token; a loopback server answers only to `Host: localhost` or
    its bound address (403 otherwise). Back-pressure: a submission is 429 past
    `admission.max_queued_jobs` queued jobs, 503 when no validation slot frees in time; both
    with `Retry-After`.

    Errors: every 4xx/5xx body is an `Error` — the server's own answers included: a bad query or
    path parameter (400, `fields[0].field` names it: `limit`, `id`), an unknown route (404), a
    known route with another method (405 with an `Allow` header) and a panic inside a handler
    (500; the panic fails that request only). Invalid input is answered before anything is
    written. TOML `nan`/`inf` are 422 naming the field (JSON has no such numbers).

    Budgets: every job's kind states its size from its parsed spec — particles held at once
    (all replicates), simulated time per run, and steps where the spec fixes the time step — and
    it is checked against `limits.max_particles`, `limits.max_simulated_s` and `limits.max_steps`
    before anything is built (422 naming the field that sets it, e.g. `spec.generators[1].count`,
    `spec.layers[0].soil_mass_g`, `spec.duration_s`). A campaign is checked on every design point
    it may run.

    Idempotency-Key: one namespace across `POST /jobs` and `POST /campaigns`; a key creates
    exactly one resource, also under concurrent requests.
    Submissions (`POST /jobs`, `POST /campaigns`) accept JSON, or TOML with
    `Content-Type: application/toml`.
  license:
    name: MIT OR Apache-2.0
servers:
  - url: http://127.0.0.1:8080
security:
  - {}
  - bearer: []
tags:
  - name: operations
  - name: jobs
  - name: campaigns
  - name: records
  - name: tokens
paths:
  /health:
    get:
      tags: [operations]
      operationId: health
      summary: Liveness and store reachability.
      security: []
      responses:
        "200":
          description: The server and its store are up.
          content:
            application/json:
              schema: { $ref: "#/components/schemas/Health" }
        "503":
          description: The store is unreachable or did not answer within 0.7 s (the answer comes within 1 s).
          content:
            application/json:
              schema: { $ref: "#/components/schemas/Health" }
  /metrics:
    get:
      tags: [operations]
      operationId: metrics
      summary: Prometheus text exposition (format 0.0.4); needs a read token once tokens are on (auth.metrics_need_token).
      description: |
        `demcal_jobs{kind,state}`, `demcal_queue_depth`, `demcal_jobs_running`, `demcal_workers`,
        `demcal_campaigns_running`, `demcal_submissions_total{outcome}` and the histogram
        `demcal_run_duration_seconds{kind,outcome}`.
      responses:
        "200":
          description: Metrics.
          content:
            text/plain:
              schema: { type: string }
        "401": { $ref: "#/components/responses/Unauthorized" }
        "403": { $ref: "#/components/responses/Forbidden" }
  /api/v1/jobs:
    post:
      tags: [jobs]
      operationId: submitJob
      summary: Submit a job (or, with kind = campaign, a campaign).
      parameters:
        - $ref: "#/components/parameters/IdempotencyKey"
      requestBody:
        required: true
        content:
          application/json:
            schema: { $ref: "#/components/schemas/JobSubmission" }
          application/toml:
            schema: { $ref: "#/components/schemas/JobSubmission" }
      responses:
        "201":
          description: Created and queued.
          headers:
            Location: { schema: { type: string } }
          content:
            application/json:
              schema: { $ref: "#/components/schemas/Job" }
        "200":
          description: A repeated Idempotency-Key with the same body; the first job.
          content:
            application/json:
              schema: { $ref: "#/components/schemas/Job" }
        "400": { $ref: "#/components/responses/BadRequest" }
        "401": { $ref: "#/components/responses/Unauthorized" }
        "403": { $ref: "#/components/responses/Forbidden" }
        "409": { $ref: "#/components/responses/Conflict" }
        "413": { $ref: "#/components/responses/TooLarge" }
        "415": { $ref: "#/components/responses/UnsupportedMediaType" }
        "422": { $ref: "#/components/responses/Invalid" }
        "429": { $ref: "#/components/responses/QueueFull" }
        "503": { $ref: "#/components/responses/Busy" }
    get:
      tags: [jobs]
      operationId: listJobs
      summary: List jobs, newest first, filtered and paginated.
      parameters:
        - name: status
          in: query
          schema: { $ref: "#/components/schemas/JobStatus" }
        - name: kind
          in: query
          schema: { type: string }
        - name: campaign_id
          in: query
          schema: { type: string }
        - $ref: "#/components/parameters/Limit"
        - $ref: "#/components/parameters/Offset"
      responses:
        "200":
          description: A page of jobs.
          content:
            application/json:
              schema: { $ref: "#/components/schemas/JobPage" }
        "400": { $ref: "#/components/responses/BadRequest" }
        "401": { $ref: "#/components/responses/Unauthorized" }
  /api/v1/jobs/{id}:
    parameters:
      - $ref: "#/components/parameters/JobId"
    get:
      tags: [jobs]
      operationId: getJob
      summary: A job's status, progress (0-1), timestamps, error and spec.
      responses:
        "200":
          description: The job.
          content:
            application/json:
              schema:
                allOf:
                  - $ref: "#/components/schemas/Job"
                  - type: object
                    properties:
                      spec: { type: object }
        "401": { $ref: "#/components/responses/Unauthorized" }
        "404": { $ref: "#/components/responses/NotFound" }
    delete:
      tags: [jobs]
      operationId: cancelJob
      summary: Cancel a job (its record stays, status cancelled). A queued job never starts; a running one stops at its next progress check (within 1 s).
      responses:
        "200":
          description: The job was queued and is now cancelled.
          content:
            application/json:
              schema: { $ref: "#/components/schemas/Job" }
        "202":
          description: The job is running; it has been asked to stop.
          content:
            application/json:
              schema: { $ref: "#/components/schemas/Job" }
        "401": { $ref: "#/components/responses/Unauthorized" }
        "403": { $ref: "#/components/responses/Forbidden" }
        "404": { $ref: "#/components/responses/NotFound" }
        "409": { $ref: "#/components/responses/Conflict" }
  /api/v1/jobs/{id}/result:
    parameters:
      - $ref: "#/components/parameters/JobId"
    get:
      tags: [jobs]
      operationId: getJobResult
      summary: The stored result of a succeeded job (the JSON `demcal run` prints).
      responses:
        "200":
          description: The result; it carries seed, input_hash and engine_version.
          content:
            application/json:
              schema: { $ref: "#/components/schemas/Result" }
        "401": { $ref: "#/components/responses/Unauthorized" }
        "404": { $ref: "#/components/responses/NotFound" }
        "409": { $ref: "#/components/responses/Conflict" }
  /api/v1/jobs/{id}/plot.svg:
    parameters:
      - $ref: "#/components/parameters/JobId"
    get:
      tags: [jobs]
      operationId: getJobPlot
      summary: The SVG plot of a succeeded job's result (pile profile, force-displacement curve, ...).
      responses:
        "200":
          description: SVG.
          content:
            image/svg+xml:
              schema: { type: string }
        "401": { $ref: "#/components/responses/Unauthorized" }
        "404": { $ref: "#/components/responses/NotFound" }
        "409": { $ref: "#/components/responses/Conflict" }
  /api/v1/jobs/{id}/report:
    parameters:
      - $ref: "#/components/parameters/JobId"
    get:
      tags: [jobs]
      operationId: getJobReport
      summary: HTML report of a succeeded gap job (discrepancy, ranked candidates, cause, gain, stored parameter sets, SVG).
      responses:
        "200":
          description: HTML.
          content:
            text/html:
              schema: { type: string }
        "401": { $ref: "#/components/responses/Unauthorized" }
        "404": { $ref: "#/components/responses/NotFound" }
        "409": { $ref: "#/components/responses/Conflict" }
  /api/v1/campaigns:
    post:
      tags: [campaigns]
      operationId: createCampaign
      summary: Start a calibration campaign.
      parameters:
        - $ref: "#/components/parameters/IdempotencyKey"
      requestBody:
        required: true
        content:
          application/json:
            schema: { $ref: "#/components/schemas/CampaignPlan" }
          application/toml:
            schema: { $ref: "#/components/schemas/CampaignPlan" }
      responses:
        "201":
          description: Created; its first stage is queued.
          headers:
            Location: { schema: { type: string } }
          content:
            application/json:
              schema:
                allOf:
                  - $ref: "#/components/schemas/CampaignSummary"
                  - type: object
                    properties:
                      runs_planned: { type: integer }
        "200":
          description: A repeated Idempotency-Key with the same body; the first campaign.
          content:
            application/json:
              schema: { $ref: "#/components/schemas/CampaignSummary" }
        "400": { $ref: "#/components/responses/BadRequest" }
        "401": { $ref: "#/components/responses/Unauthorized" }
        "403": { $ref: "#/components/responses/Forbidden" }
        "409": { $ref: "#/components/responses/Conflict" }
        "413": { $ref: "#/components/responses/TooLarge" }
        "415": { $ref: "#/components/responses/UnsupportedMediaType" }
        "422": { $ref: "#/components/responses/Invalid" }
        "429": { $ref: "#/components/responses/QueueFull" }
        "503": { $ref: "#/components/responses/Busy" }
    get:
      tags: [campaigns]
      operationId: listCampaigns
      summary: List campaigns, newest first.
      parameters:
        - $ref: "#/components/parameters/Limit"
        - $ref: "#/components/parameters/Offset"
      responses:
        "200":
          description: A page of campaigns.
          content:
            application/json:
              schema:
                type: object
                required: [items, total, limit, offset]
                properties:
                  items:
                    type: array
                    items: { $ref: "#/components/schemas/CampaignSummary" }
                  total: { type: integer }
                  limit: { type: integer }
                  offset: { type: integer }
        "400": { $ref: "#/components/responses/BadRequest" }
        "401": { $ref: "#/components/responses/Unauthorized" }
  /api/v1/campaigns/{id}:
    parameters:
      - $ref: "#/components/parameters/CampaignId"
    get:
      tags: [campaigns]
      operationId: getCampaign
      summary: A campaign's stage, every DOE run, the fits with ANOVA, the optimum and the verification.
      responses:
        "200":
          description: The campaign.
          content:
            application/json:
              schema: { $ref: "#/components/schemas/Campaign" }
        "401": { $ref: "#/components/responses/Unauthorized" }
        "404": { $ref: "#/components/responses/NotFound" }
    delete:
      tags: [campaigns]
      operationId: cancelCampaign
      summary: Cancel a campaign and its remaining runs.
      responses:
        "200":
          description: Cancelled; running jobs listed in running_jobs_stopping stop within 1 s.
          content:
            application/json:
              schema:
                allOf:
                  - $ref: "#/components/schemas/CampaignSummary"
                  - type: object
                    properties:
                      running_jobs_stopping:
                        type: array
                        items: { type: string }
        "401": { $ref: "#/components/responses/Unauthorized" }
        "403": { $ref: "#/components/responses/Forbidden" }
        "404": { $ref: "#/components/responses/NotFound" }
        "409": { $ref: "#/components/responses/Conflict" }
  /api/v1/campaigns/{id}/report:
    parameters:
      - $ref: "#/components/parameters/CampaignId"
    get:
      tags: [campaigns]
      operationId: getCampaignReport
      summary: HTML report with the run tables, ANOVA, optimum, verification and SVG plots.
      responses:
        "200":
          description: HTML.
          content:
            text/html:
              schema: { type: string }
        "401": { $ref: "#/components/responses/Unauthorized" }
        "404": { $ref: "#/components/responses/NotFound" }
  /api/v1/parameter-sets:
    post:
      tags: [records]
      operationId: createParameterSet
      summary: Store a parameter set (a new version of its name, with optional lineage).
      requestBody:
        required: true
        content:
          application/json:
            schema: { $ref: "#/components/schemas/NewParameterSet" }
      responses:
        "201":
          description: Stored.
          content:
            application/json:
              schema: { $ref: "#/components/schemas/ParameterSet" }
        "400": { $ref: "#/components/responses/BadRequest" }
        "401": { $ref: "#/components/responses/Unauthorized" }
        "403": { $ref: "#/components/responses/Forbidden" }
        "413": { $ref: "#/components/responses/TooLarge" }
        "415": { $ref: "#/components/responses/UnsupportedMediaType" }
        "422": { $ref: "#/components/responses/Invalid" }
    get:
      tags: [records]
      operationId: listParameterSets
      summary: List parameter sets, optionally of one name.
      parameters:
        - name: name
          in: query
          schema: { type: string }
      responses:
        "200":
          description: Parameter sets.
          content:
            application/json:
              schema:
                type: object
                required: [items]
                properties:
                  items:
                    type: array
                    items: { $ref: "#/components/schemas/ParameterSet" }
        "400": { $ref: "#/components/responses/BadRequest" }
        "401": { $ref: "#/components/responses/Unauthorized" }
  /api/v1/parameter-sets/{id}:
    parameters:
      - name: id
        in: path
        required: true
        description: A positive integer id (int64); a non-integer is a 400 naming `id`.
        schema: { type: integer, format: int64, minimum: 1, maximum: 9223372036854775807 }
    get:
      tags: [records]
      operationId: getParameterSet
      summary: A parameter set with its lineage (itself first, then its ancestors).
      responses:
        "200":
          description: The parameter set.
          content:
            application/json:
              schema:
                allOf:
                  - $ref: "#/components/schemas/ParameterSet"
                  - type: object
                    properties:
                      lineage:
                        type: array
                        items:
                          type: object
                          properties:
                            id: { type: integer }
                            name: { type: string }
                            version: { type: integer }
                            source: { type: string }
        "400": { $ref: "#/components/responses/BadRequest" }
        "401": { $ref: "#/components/responses/Unauthorized" }
        "404": { $ref: "#/components/responses/NotFound" }
  /api/v1/measurements:
    post:
      tags: [records]
      operationId: createMeasurements
      summary: Store lab measurements.
      requestBody:
        required: true
        content:
          application/json:
            schema:
              type: object
              required: [items]
              additionalProperties: false
              properties:
                items:
                  type: array
                  minItems: 1
                  items: { $ref: "#/components/schemas/NewMeasurement" }
      responses:
        "201":
          description: Stored.
          content:
            application/json:
              schema:
                type: object
                properties:
                  ids:
                    type: array
                    items: { type: integer }
        "400": { $ref: "#/components/responses/BadRequest" }
        "401": { $ref: "#/components/responses/Unauthorized" }
        "403": { $ref: "#/components/responses/Forbidden" }
        "413": { $ref: "#/components/responses/TooLarge" }
        "415": { $ref: "#/components/responses/UnsupportedMediaType" }
        "422": { $ref: "#/components/responses/Invalid" }
    get:
      tags: [records]
      operationId: listMeasurements
      summary: List measurements, optionally of one experiment and quantity.
      parameters:
        - name: experiment
          in: query
          schema: { type: string }
        - name: quantity
          in: query
          schema: { type: string }
      responses:
        "200":
          description: Measurements.
          content:
            application/json:
              schema:
                type: object
                required: [items]
                properties:
                  items:
                    type: array
                    items: { $ref: "#/components/schemas/Measurement" }
        "400": { $ref: "#/components/responses/BadRequest" }
        "401": { $ref: "#/components/responses/Unauthorized" }
  /api/v1/tokens:
    post:
      tags: [tokens]
      operationId: createToken
      summary: Create an API token (admin). The plain token is returned once; only its hash is stored.
      requestBody:
        required: true
        content:
          application/json:
            schema:
              type: object
              required: [name, role]
              additionalProperties: false
              properties:
                name: { $ref: "#/components/schemas/Name" }
                role: { $ref: "#/components/schemas/Role" }
      responses:
        "201":
          description: Created.
          content:
            application/json:
              schema:
                type: object
                required: [token, id, name, role]
                properties:
                  token: { type: string, description: "dmc_ followed by 64 hex digits" }
                  id: { type: integer }
                  name: { type: string }
                  role: { $ref: "#/components/schemas/Role" }
        "400": { $ref: "#/components/responses/BadRequest" }
        "401": { $ref: "#/components/responses/Unauthorized" }
        "403": { $ref: "#/components/responses/Forbidden" }
        "415": { $ref: "#/components/responses/UnsupportedMediaType" }
        "422": { $ref: "#/components/responses/Invalid" }
    get:
      tags: [tokens]
      operationId: listTokens
      summary: List tokens (never their values) (admin).
      responses:
        "200":
          description: Tokens.
          content:
            application/json:
              schema:
                type: object
                required: [items]
                properties:
                  items:
                    type: array
                    items: { $ref: "#/components/schemas/Token" }
        "401": { $ref: "#/components/responses/Unauthorized" }
        "403": { $ref: "#/components/responses/Forbidden" }
  /api/v1/tokens/{id}:
    parameters:
      - name: id
        in: path
        required: true
        description: A positive integer id (int64); a non-integer is a 400 naming `id`.
        schema: { type: integer, format: int64, minimum: 1, maximum: 9223372036854775807 }
    delete:
      tags: [tokens]
      operationId: revokeToken
      summary: Revoke a token (admin).
      responses:
        "204": { description: Revoked. }
        "400": { $ref: "#/components/responses/BadRequest" }
        "401": { $ref: "#/components/responses/Unauthorized" }
        "403": { $ref: "#/components/responses/Forbidden" }
        "404": { $ref: "#/components/responses/NotFound" }
  /api/v1/events:
    get:
      tags: [operations]
      operationId: streamEvents
      summary: Server-Sent Events of every job and campaign state or progress change (the dashboard's live feed).
      description: |
        A `text/event-stream` that stays open (a comment every 15 s keeps it alive). Each event is a
        snapshot, so a repeated one is harmless: `event: job` with a `JobEvent`, `event: campaign`
        with a `CampaignEvent`, and `event: lagged` when the client read too slowly (data: the
        number of events dropped) or more changed since `since` than a replay holds (data:
        `replay`) — reload the view then. The feed reads the store (changed rows every 300 ms),
        so it also reports jobs that other processes sharing the database run. With `since`, the
        changes from that time on are sent first (up to 2000 per kind), so a page read at
        `since` misses nothing. Needs `read`; the dashboard's login cookie
        (`demcal_token`) is accepted here like a bearer token, because `EventSource` cannot send
        headers (a cookie authenticates GET requests only).
      parameters:
        - name: since
          in: query
          required: false
          description: Unix time in milliseconds; replay the changes from then on before the live ones.
          schema: { type: integer, format: int64, minimum: 0, maximum: 9223372036854775807 }
      responses:
        "200":
          description: The event stream (until the client disconnects or the server stops).
          content:
            text/event-stream:
              schema: { type: string }
        "400": { $ref: "#/components/responses/BadRequest" }
        "401": { $ref: "#/components/responses/Unauthorized" }
        "403": { $ref: "#/components/responses/Forbidden" }
components:
  securitySchemes:
    bearer:
      type: http
      scheme: bearer
      description: A token from `demcal token create --role read|submit|admin` or POST /api/v1/tokens.
  parameters:
    JobId:
      name: id
      in: path
      required: true
      schema: { type: string, format: uuid }
    CampaignId:
      name: id
      in: path
      required: true
      schema: { type: string, format: uuid }
    IdempotencyKey:
      name: Idempotency-Key
      in: header
      required: false
      description: 1-200 visible ASCII characters. A repeated key with the same body returns the first resource (200); with a different body, 409.
      schema: { type: string, minLength: 1, maxLength: 200 }
    Limit:
      name: limit
      in: query
      description: Page size, 1 to limits.max_page_size (500 unless configured; default 50).
      schema: { type: integer, minimum: 1, maximum: 500, default: 50 }
    Offset:
      name: offset
      in: query
      description: Items to skip; past the end the page is empty.
      schema: { type: integer, minimum: 0, default: 0 }
  responses:
    BadRequest:
      description: Malformed JSON/TOML, or a bad or unknown query parameter, path parameter or header (fields[0].field names it).
      content:
        application/json:
          schema: { $ref: "#/components/schemas/Error" }
    Unauthorized:
      description: Missing or unknown bearer token.
      headers:
        WWW-Authenticate: { schema: { type: string, const: Bearer } }
      content:
        application/json:
          schema: { $ref: "#/components/schemas/Error" }
    Forbidden:
      description: >-
        The token's role is too low for this call (`forbidden`); or a state-changing request from
        a page of another origin without a bearer token (`cross_site`: its `Origin` is not the
        `Host` it was sent to, or `Sec-Fetch-Site` is `cross-site` or `same-site`); or, on a
        loopback bind, a `Host` that is not `localhost`, the bound address or one of
        `server.allowed_hosts` (`host_not_allowed`); or the first token requested without
        `auth.bootstrap_secret` (`bootstrap_required`).
      content:
        application/json:
          schema: { $ref: "#/components/schemas/Error" }
    NotFound:
      description: No such resource.
      content:
        application/json:
          schema: { $ref: "#/components/schemas/Error" }
    Conflict:
      description: The request conflicts with the resource's state (finished job, reused idempotency key, ...).
      content:
        application/json:
          schema: { $ref: "#/components/schemas/Error" }
    TooLarge:
      description: The body is larger than limits.max_body_bytes.
      content:
        application/json:
          schema: { $ref: "#/components/schemas/Error" }
    UnsupportedMediaType:
      description: >-
        The body's Content-Type is not application/json (or, for submissions, application/toml).
        Bodies a browser sends across sites without a preflight (text/plain, forms) are refused.
      content:
        application/json:
          schema: { $ref: "#/components/schemas/Error" }
    QueueFull:
      description: admission.max_queued_jobs jobs are queued; retry after `Retry-After` seconds.
      headers:
        Retry-After: { schema: { type: integer } }
      content:
        application/json:
          schema: { $ref: "#/components/schemas/Error" }
    Busy:
      description: >-
        Every validation slot is taken and the wait for one is over (admission.validation_slots,
        validation_waiters, validation_wait_ms); retry after `Retry-After` seconds.
      headers:
        Retry-After: { schema: { type: integer } }
      content:
        application/json:
          schema: { $ref: "#/components/schemas/Error" }
    Invalid:
      description: The body parsed but fields are invalid; nothing was written.
      content:
        application/json:
          schema: { $ref: "#/components/schemas/Error" }
  schemas:
    JobEvent:
      description: "Data of an `event: job` of `GET /api/v1/events`."
      type: object
      required: [id, kind, status, progress, cancel_requested, created_at, updated_at]
      properties:
        id: { type: string }
        kind: { type: string }
        status: { type: string, enum: [queued, running, succeeded, failed, cancelled] }
        progress: { type: number, minimum: 0, maximum: 1 }
        campaign_id: { type: [string, "null"] }
        cancel_requested: { type: boolean }
        error: { type: [string, "null"] }
        created_at: { type: integer, description: Unix time in milliseconds. }
        updated_at: { type: integer, description: Unix time in milliseconds. }
    CampaignEvent:
      description: "Data of an `event: campaign` of `GET /api/v1/events`; runs counted by their jobs' state."
      type: object
      required: [id, name, kind, status, stage, created_at, updated_at, runs_total, runs_succeeded, runs_running, runs_unsuccessful]
      properties:
        id: { type: string }
        name: { type: string }
        kind: { type: string }
        status: { type: string, enum: [running, succeeded, failed, cancelled] }
        stage: { type: string, enum: [steepest, box_behnken, verification, done] }
        error: { type: [string, "null"] }
        created_at: { type: integer }
        updated_at: { type: integer }
        runs_total: { type: integer }
        runs_succeeded: { type: integer }
        runs_running: { type: integer }
        runs_unsuccessful: { type: integer, description: Failed or cancelled. }
    Error:
      type: object
      required: [error]
      properties:
        error:
          type: object
          required: [code, message]
          properties:
            code:
              type: string
              enum: [malformed_json, invalid, bad_parameter, not_found, method_not_allowed, conflict, payload_too_large, unauthorized, forbidden, unsupported_media_type, cross_site, bootstrap_required, host_not_allowed, queue_full, busy, internal]
            message: { type: string }
            fields:
              type: array
              description: One entry per offending field (dotted path, e.g. spec.soil.restitution).
              items:
                type: object
                required: [field, message]
                properties:
                  field: { type: string }
                  message: { type: string }
    Name:
      type: string
      minLength: 1
      maxLength: 200
      pattern: "\\S"
      description: A label of 1 to 200 characters, not only whitespace.
    Health:
      type: object
      required: [status, database, engine_version, uptime_s, workers]
      properties:
        status: { type: string, enum: [ok, unavailable] }
        database: { $ref: "#/components/schemas/DatabaseState" }
        engine_version: { type: string }
        uptime_s: { type: number }
        workers: { type: integer, description: Simulation slots of this process (0 under --no-local-workers). }
    DatabaseState:
      type: object
      required: [state, backend]
      properties:
        state:
          type: string
          enum: [ok, unreachable, timeout]
          description: ok; unreachable (it answered with an error); timeout (no answer within 0.7 s).
        backend: { type: string, enum: [sqlite, postgres] }
    JobStatus:
      type: string
      enum: [queued, running, succeeded, failed, cancelled]
    JobSubmission:
      type: object
      required: [kind, spec]
      additionalProperties: false
      properties:
        kind:
          type: string
          enum: [scene, repose, tensile, mixture_repose, gap, campaign]
          description: A lab experiment, the model-gap analysis or a campaign (whose spec is a CampaignPlan).
        spec:
          type: object
          description: The experiment object `demcal run` reads (for campaign, a CampaignPlan). Server limits apply to its stated budget (limits.max_particles, max_simulated_s, max_steps, max_replicates).
        priority:
          type: integer
          minimum: -100
          maximum: 100
          default: 0
    Job:
      type: object
      required: [id, kind, status, progress, attempt, created_at, links]
      properties:
        id: { type: string, format: uuid }
        kind: { type: string }
        status: { $ref: "#/components/schemas/JobStatus" }
        progress: { type: number, minimum: 0, maximum: 1 }
        priority: { type: integer }
        attempt: { type: integer, description: Times the job was started. }
        crash_count: { type: integer, description: Starts that ended in a server crash or an expired lease. }
        cancel_requested: { type: boolean }
        campaign_id: { type: [string, "null"] }
        input_hash: { type: string }
        error: { type: [string, "null"] }
        created_at: { type: string, format: date-time }
        started_at: { type: [string, "null"], format: date-time }
        finished_at: { type: [string, "null"], format: date-time }
        updated_at: { type: string, format: date-time }
        links:
          type: object
          properties:
            self: { type: string }
            result: { type: string }
            plot: { type: string }
            report: { type: string, description: "HTML report page (gap jobs only)" }
    JobPage:
      type: object
      required: [items, total, limit, offset]
      properties:
        items:
          type: array
          items: { $ref: "#/components/schemas/Job" }
        total: { type: integer }
        limit: { type: integer }
        offset: { type: integer }
    Result:
      type: object
      description: What `demcal run` prints for the spec (angle_deg, peak_force_n, ...).
      required: [seed, input_hash, engine_version]
      properties:
        seed: { type: integer }
        input_hash: { type: string }
        engine_version: { type: string }
      additionalProperties: true
    CampaignPlan:
      type: object
      required: [name, template, factors, responses]
      additionalProperties: false
      properties:
        name: { $ref: "#/components/schemas/Name" }
        template:
          type: object
          description: An experiment spec (repose, tensile, ...; `experiment` names it) with a placeholder number at every factor path.
        factors:
          type: array
          minItems: 3
          maxItems: 7
          items:
            type: object
            required: [name, path]
            additionalProperties: false
            properties:
              name: { $ref: "#/components/schemas/Name" }
              path: { type: string, description: "JSON pointer into the template, e.g. /soil/restitution; each factor its own path, never /seed (each run's seed is set from the plan's)" }
        responses:
          type: array
          minItems: 1
          items:
            type: object
            required: [name, target]
            additionalProperties: false
            properties:
              name: { type: string, minLength: 1, pattern: "\\S", description: "A numeric result field (angle_deg), a JSON pointer, or a field holding {mean}" }
              target: { type: number }
              weight: { type: number, exclusiveMinimum: 0, maximum: 10, default: 1 }
              importance: { type: integer, minimum: 1, maximum: 5, default: 3 }
              tolerance: { type: number, exclusiveMinimum: 0 }
        steepest:
          type: object
          required: [start, step, points]
          additionalProperties: false
          properties:
            start: { type: array, items: { type: number } }
            step: { type: array, items: { type: number } }
            points: { type: integer, minimum: 2, maximum: 30 }
        box_behnken:
          type: object
          additionalProperties: false
          properties:
            centre_points: { type: integer, minimum: 1, maximum: 20, default: 5 }
            replicates: { type: integer, minimum: 1, maximum: 5, default: 1, description: Runs per design point, each on its own seed. }
            centre: { type: array, items: { type: number }, description: Required without a steepest path. }
            half_range: { type: array, items: { type: number, exclusiveMinimum: 0 }, description: Required without a steepest path. }
        verification:
          type: object
          additionalProperties: false
          properties:
            replicates: { type: integer, minimum: 1, maximum: 50, default: 10, description: Fresh seeds per verification. }
            confidence: { type: number, exclusiveMinimum: 0.5, exclusiveMaximum: 1, default: 0.95 }
        sequential:
          type: object
          additionalProperties: false
          description: "The noisy root search after the one-shot optimum (docs/doe.md, Sequential stage): probes along one factor until a verification on fresh seeds passes (mean within tolerance, target inside its 95 % CI) or max_runs are spent."
          properties:
            enabled: { type: boolean, description: "Default: on with one response, off with several (the paper's one-shot method)." }
            factor: { type: string, description: "The factor searched; default the one with the largest effect at the one-shot optimum." }
            replicates: { type: integer, minimum: 2, maximum: 20, default: 4, description: Seeds per probe. }
            max_runs: { type: integer, minimum: 3, maximum: 500, default: 40, description: "Runs per target, verifications and replacement pours included; at least replicates + verification.replicates." }
            bounds: { type: array, items: { type: number }, minItems: 2, maxItems: 2, description: "[low, high] of the searched factor; default the design box widened to twice its half ranges." }
        targets:
          type: array
          maxItems: 8
          description: "Several measured values of the one response, calibrated on one shared path and design (e.g. the four Korla layers); each verified target stores the parameter set <name>-<target name>."
          items:
            type: object
            required: [name, value]
            additionalProperties: false
            properties:
              name: { type: string, minLength: 1, maxLength: 100, pattern: "\\S" }
              value: { type: number }
              tolerance: { type: number, exclusiveMinimum: 0 }
              set: { type: object, description: "Template fields (JSON pointer -> value) this target's runs and parameter set carry, e.g. {\"/layer\": \"50-100\"}; labels only." }
        no_heap_replacements: { type: integer, minimum: 0, maximum: 10, default: 3, description: Replacement pours under no_heap = replace. }
        seed: { type: integer, minimum: 0, default: 1 }
        note: { type: string }
        no_heap:
          type: string
          enum: [replace, stop, skip]
          default: replace
          description: "A repose run whose heap did not form is a failed measurement: replace pours it again on a new seed (up to no_heap_replacements times) and records a point where every pour failed as infeasible; skip records it infeasible at once; stop fails the campaign naming it."
    CampaignStatus:
      type: string
      enum: [running, succeeded, failed, cancelled]
    CampaignSummary:
      type: object
      required: [id, name, kind, status, stage, created_at, links]
      properties:
        id: { type: string, format: uuid }
        name: { type: string }
        kind: { type: string }
        status: { $ref: "#/components/schemas/CampaignStatus" }
        stage: { type: string, enum: [steepest, box_behnken, verification, done] }
        error: { type: [string, "null"] }
        created_at: { type: string, format: date-time }
        updated_at: { type: string, format: date-time }
        finished_at: { type: [string, "null"], format: date-time }
        links:
          type: object
          properties:
            self: { type: string }
            report: { type: string }
            jobs: { type: string }
    DoeRun:
      type: object
      properties:
        stage: { type: string, enum: [steepest, box_behnken, verification] }
        run_order: { type: integer, minimum: 1 }
        label: { type: string }
        coded: { type: array, items: { type: number } }
        actual: { type: array, items: { type: number } }
        seed: { type: integer }
        job_id: { type: string }
        job_status: { $ref: "#/components/schemas/JobStatus" }
        job_error: { type: [string, "null"] }
        responses: { type: [object, "null"] }
    Campaign:
      allOf:
        - $ref: "#/components/schemas/CampaignSummary"
        - type: object
          properties:
            progress:
              type: object
              properties:
                runs_total: { type: integer }
                runs_succeeded: { type: integer }
            plan: { $ref: "#/components/schemas/CampaignPlan" }
            steepest: { type: [object, "null"], description: Chosen path point and the rule. }
            box_behnken: { type: [object, "null"], description: Centre and half ranges of the design. }
            optimum: { type: [object, "null"], description: "Desirability optimum: coded, actual, predictions." }
            target_set: { type: [object, "null"], description: Share of the design box meeting the targets within tolerance. }
            no_heap_runs: { type: array, items: { type: object }, description: "Runs whose heap did not form (stage, run, label, job, seed, causes)." }
            infeasible: { type: array, items: { type: object }, description: "Design points where every pour formed no heap (stage, label, actual, pours, causes)." }
            replacements: { type: array, items: { type: object }, description: "Replacement pours (stage, run_order, replaces)." }
            sequential:
              type: array
              items: { type: object }
              description: "Per target: the searched factor, the line, every round (probe or verification, setting, runs, verdict), the latest proposal (probes, seed sd, bracket, slope) and the outcome (ended_by verified | budget | unreachable, calibrated factors, verification, rule, target_set)." 
            verification:
              type: [array, "null"]
              description: Per response, the mean of the replicates against the fit's prediction interval and the error against the target.
              items: { type: object }
            runs:
              type: array
              items: { $ref: "#/components/schemas/DoeRun" }
            fits:
              type: object
              description: Per response, the quadratic fit (coded and actual coefficients, ANOVA, lack of fit, pure error, R2).
              additionalProperties: { type: object }
    Role:
      type: string
      enum: [read, submit, admin]
    Token:
      type: object
      properties:
        id: { type: integer }
        name: { type: string }
        role: { $ref: "#/components/schemas/Role" }
        created_at: { type: integer, description: epoch ms }
        revoked_at: { type: [integer, "null"] }
    NewParameterSet:
      type: object
      required: [name, params]
      additionalProperties: false
      properties:
        name: { $ref: "#/components/schemas/Name" }
        params: { type: object }
        parent_id: { type: [integer, "null"], description: An existing parameter set (422 otherwise). }
        source: { oneOf: [{ $ref: "#/components/schemas/Name" }, { type: "null" }], default: manual, description: "null or absent: manual" }
        note: { type: [string, "null"], maxLength: 10000 }
    ParameterSet:
      type: object
      properties:
        id: { type: integer }
        name: { type: string }
        version: { type: integer }
        parent_id: { type: [integer, "null"] }
        source: { type: string }
        campaign_id: { type: [string, "null"] }
        params: { type: object }
        note: { type: [string, "null"] }
        created_at: { type: integer, description: epoch ms }
    NewMeasurement:
      type: object
      required: [experiment, quantity, value, unit]
      additionalProperties: false
      properties:
        experiment: { $ref: "#/components/schemas/Name" }
        quantity: { $ref: "#/components/schemas/Name" }
        value: { type: number }
        unit: { $ref: "#/components/schemas/Name" }
        sd: { type: [number, "null"], minimum: 0 }
        n: { type: [integer, "null"], minimum: 1, maximum: 1000000000 }
        condition: { type: [object, "null"] }
        source: { oneOf: [{ $ref: "#/components/schemas/Name" }, { type: "null" }] }
    Measurement:
      type: object
      properties:
        id: { type: integer }
        experiment: { type: string }
        quantity: { type: string }
        value: { type: number }
        unit: { type: string }
        sd: { type: [number, "null"] }
        n: { type: [integer, "null"] }
        condition: { type: object }
        source: { type: [string, "null"] }
        created_at: { type: integer, description: epoch ms }
