//! `GET /api/v1/events`: Server-Sent Events with every change of a job's or a campaign's state
//! or progress, for the dashboard's live tables (and any script that would otherwise poll).
//!
//! The feed is built on the store, not on in-process notifications, because the jobs may run in
//! other processes (a fleet of workers sharing the database): one poller per server reads the job
//! and campaign rows whose `updated_at` moved ([`Store::job_briefs_changed_since`]) every
//! [`POLL_EVERY`], keeps what it last sent per row, and broadcasts only real changes (state,
//! progress, stage, run counts, error) through a tokio broadcast channel shared by all subscribers.
//! The poller runs only while somebody listens. Each poll re-reads a trailing [`OVERLAP_MS`]
//! window, so a row whose commit landed after a later timestamp (another process's clock, a slow
//! transaction) is still seen; the per-row memory turns the re-reads into no events.
//!
//! A client that rendered a page at time `t` connects with `?since=t` and first gets the changes
//! from `t` on (bounded by [`REPLAY_LIMIT`] rows), so nothing that happened between the page's
//! query and the connection is lost. Events are idempotent snapshots (`event: job` /
//! `event: campaign`, data the [`JobBrief`] / [`CampaignBrief`] JSON), so repeats are harmless. A
//! subscriber that falls more than [`CHANNEL_CAPACITY`] events behind gets one `event: lagged`
//! (reload the view) and continues with the newest changes.

use std::collections::{HashMap, VecDeque};
use std::convert::Infallible;
use std::sync::{Arc, Mutex};
use std::time::Duration;

use axum::Extension;
use axum::response::sse::{Event, KeepAlive, Sse};
use futures_util::Stream;
use serde::Deserialize;
use tokio::sync::{broadcast, watch};

use super::error::ApiError;
use super::extract::ApiQuery;
use crate::store::{CampaignBrief, JobBrief, Store, now_ms};

/// How often the poller reads the store while anybody listens.
pub const POLL_EVERY: Duration = Duration::from_millis(300);
/// How far back each poll re-reads (see the module header).
pub const OVERLAP_MS: i64 = 5_000;
/// Events a slow subscriber may fall behind before it is told it lagged.
pub const CHANNEL_CAPACITY: usize = 4096;
/// Rows replayed for `?since=`, per table.
pub const REPLAY_LIMIT: i64 = 2_000;
/// Rows read per table and poll; a burst larger than this is read over several polls.
const POLL_LIMIT: i64 = 5_000;

/// One change, as sent.
#[derive(Debug, Clone)]
pub enum Change {
    Job(JobBrief),
    Campaign(CampaignBrief),
}

impl Change {
    fn to_event(&self) -> Event {
        let (name, data) = match self {
            Change::Job(j) => ("job", serde_json::to_string(j)),
            Change::Campaign(c) => ("campaign", serde_json::to_string(c)),
        };
        Event::default()
            .event(name)
            .data(data.unwrap_or_else(|_| "{}".into()))
    }
}

/// The shared feed: the broadcast channel, the poller's on/off state and the shutdown signal.
#[derive(Clone)]
pub struct Hub {
    inner: Arc<Inner>,
}

struct Inner {
    store: Store,
    tx: broadcast::Sender<Arc<Change>>,
    /// Whether a poller task is running; changed only under this lock, together with the
    /// subscriber count check, so a new subscriber never finds a poller that is about to stop.
    polling: Mutex<bool>,
    closed: watch::Sender<bool>,
    period: Duration,
}

impl Hub {
    pub fn new(store: Store) -> Hub {
        Hub::with_period(store, POLL_EVERY)
    }

    pub fn with_period(store: Store, period: Duration) -> Hub {
        let (tx, _) = broadcast::channel(CHANNEL_CAPACITY);
        let (closed, _) = watch::channel(false);
        Hub {
            inner: Arc::new(Inner {
                store,
                tx,
                polling: Mutex::new(false),
                closed,
                period,
            }),
        }
    }

    /// End every stream (server shutdown: open streams would otherwise hold the graceful
    /// shutdown forever) and stop the poller.
    pub fn close(&self) {
        let _ = self.inner.closed.send(true);
    }

    /// A receiver of all changes from now on; starts the poller if it is not running.
    pub fn subscribe(&self) -> broadcast::Receiver<Arc<Change>> {
        let rx = self.inner.tx.subscribe();
        let mut polling = self.inner.polling.lock().unwrap_or_else(|e| e.into_inner());
        if !*polling && !*self.inner.closed.borrow() {
            *polling = true;
            tokio::spawn(poll_loop(self.inner.clone()));
        }
        rx
    }
}

/// What was last sent for a row, and its `updated_at` (to forget rows that left the window).
struct Sent {
    signature: String,
    updated_at: i64,
}

fn job_signature(j: &JobBrief) -> String {
    format!(
        "{}|{}|{}|{:?}",
        j.status.as_str(),
        j.progress,
        j.cancel_requested,
        j.error
    )
}

fn campaign_signature(c: &CampaignBrief) -> String {
    format!(
        "{}|{}|{:?}|{}|{}|{}|{}",
        c.status,
        c.stage,
        c.error,
        c.runs.runs_total,
        c.runs.runs_succeeded,
        c.runs.runs_running,
        c.runs.runs_unsuccessful
    )
}

async fn poll_loop(inner: Arc<Inner>) {
    let mut closed = inner.closed.subscribe();
    let mut sent: HashMap<String, Sent> = HashMap::new();
    // Rows last changed before the poller started are only remembered, not sent: a subscriber
    // got them from its page (or its `since` replay), and sending them again on every start
    // would make a quiet feed noisy.
    let floor = now_ms();
    let mut cursor = floor - OVERLAP_MS;
    loop {
        tokio::select! {
            _ = tokio::time::sleep(inner.period) => {}
            _ = closed.wait_for(|c| *c) => break,
        }
        {
            let mut polling = inner.polling.lock().unwrap_or_else(|e| e.into_inner());
            if inner.tx.receiver_count() == 0 {
                *polling = false;
                return;
            }
        }
        let started = now_ms();
        match poll_once(&inner.store, cursor, floor, &mut sent).await {
            Ok((changes, full)) => {
                for c in changes {
                    let _ = inner.tx.send(Arc::new(c));
                }
                // A full batch: continue after it next time instead of skipping the rest.
                cursor = full.unwrap_or(started - OVERLAP_MS);
                sent.retain(|_, s| s.updated_at >= cursor);
            }
            Err(e) => tracing::warn!(error = %e, "event feed: reading changes failed; retrying"),
        }
    }
    *inner.polling.lock().unwrap_or_else(|e| e.into_inner()) = false;
}

/// The changes since `cursor` that differ from what was sent; the second value is the
/// `updated_at` to continue from when the job batch was full.
async fn poll_once(
    store: &Store,
    cursor: i64,
    floor: i64,
    sent: &mut HashMap<String, Sent>,
) -> Result<(Vec<Change>, Option<i64>), crate::store::StoreError> {
    let jobs = store.job_briefs_changed_since(cursor, POLL_LIMIT).await?;
    let full = (jobs.len() as i64 >= POLL_LIMIT)
        .then(|| jobs.last().map(|j| j.updated_at))
        .flatten();
    let mut out = Vec::new();
    let mut touched: Vec<String> = Vec::new();
    for j in jobs {
        let signature = job_signature(&j);
        let key = format!("j{}", j.id);
        if sent.get(&key).is_some_and(|s| s.signature == signature) {
            continue;
        }
        sent.insert(
            key,
            Sent {
                signature,
                updated_at: j.updated_at,
            },
        );
        if j.updated_at < floor {
            continue;
        }
        if let Some(c) = &j.campaign_id
            && !touched.contains(c)
        {
            touched.push(c.clone());
        }
        out.push(Change::Job(j));
    }
    for c in store
        .campaign_briefs(Some(cursor), &touched, POLL_LIMIT)
        .await?
    {
        let signature = campaign_signature(&c);
        let key = format!("c{}", c.id);
        if sent.get(&key).is_some_and(|s| s.signature == signature) {
            continue;
        }
        // A campaign whose row did not move (only its runs did) is remembered as of now, so it
        // stays in the window as long as its runs keep changing.
        let quiet_before_start = c.updated_at < floor && !touched.contains(&c.id);
        sent.insert(
            key,
            Sent {
                signature,
                updated_at: c.updated_at.max(now_ms()),
            },
        );
        if quiet_before_start {
            continue;
        }
        out.push(Change::Campaign(c));
    }
    Ok((out, full))
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct EventsQuery {
    since: Option<String>,
}

pub async fn stream(
    Extension(hub): Extension<Hub>,
    ApiQuery(q): ApiQuery<EventsQuery>,
) -> Result<Sse<impl Stream<Item = Result<Event, Infallible>>>, ApiError> {
    let since = q
        .since
        .as_deref()
        .map(|s| {
            s.parse::<i64>()
                .ok()
                .filter(|v| *v >= 0)
                .ok_or_else(|| ApiError::BadParameter {
                    field: "since".into(),
                    message: "a non-negative integer: Unix time in milliseconds".into(),
                })
        })
        .transpose()?;
    // Subscribe before reading the replay, so that nothing falls between the two.
    let rx = hub.subscribe();
    let mut replay: VecDeque<Event> = VecDeque::new();
    if let Some(since) = since {
        let store = &hub.inner.store;
        let jobs = store.job_briefs_changed_since(since, REPLAY_LIMIT).await?;
        let campaigns = store
            .campaign_briefs(Some(since), &[], REPLAY_LIMIT)
            .await?;
        if jobs.len() as i64 >= REPLAY_LIMIT || campaigns.len() as i64 >= REPLAY_LIMIT {
            // More changed than a replay holds: the oldest would come without the newest, so
            // the client is told to reload its view instead (and reconnects from then).
            replay.push_back(Event::default().event("lagged").data("replay"));
        } else {
            replay.extend(jobs.into_iter().map(|j| Change::Job(j).to_event()));
            replay.extend(
                campaigns
                    .into_iter()
                    .map(|c| Change::Campaign(c).to_event()),
            );
        }
    }
    let closed = hub.inner.closed.subscribe();
    let state = (replay, rx, closed);
    let events =
        futures_util::stream::unfold(state, |(mut replay, mut rx, mut closed)| async move {
            if let Some(c) = replay.pop_front() {
                return Some((Ok(c), (replay, rx, closed)));
            }
            if *closed.borrow() {
                return None;
            }
            let event = tokio::select! {
                r = rx.recv() => match r {
                    Ok(c) => c.to_event(),
                    Err(broadcast::error::RecvError::Lagged(n)) => {
                        Event::default().event("lagged").data(n.to_string())
                    }
                    Err(broadcast::error::RecvError::Closed) => return None,
                },
                _ = closed.wait_for(|c| *c) => return None,
            };
            Some((Ok(event), (replay, rx, closed)))
        });
    Ok(Sse::new(events).keep_alive(KeepAlive::default()))
}
