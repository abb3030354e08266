//! `demcal worker`: a process with no HTTP server that takes jobs from a shared store (PostgreSQL)
//! and runs them, one at a time, on a rayon pool of `--threads` threads. It also takes part in
//! lease reaping and, under the driver lease, in campaign driving, so a fleet of workers (for
//! example Slurm pilots) finishes campaigns even with no `demcal serve` running.
//!
//! Settings as for `serve`: `configs/default.toml` ← `--config FILE` ← environment ← flags.

use std::path::PathBuf;
use std::time::Duration;

use anyhow::Context;
use clap::Args;
use tokio::sync::watch;
use tracing::info;

use demcal::jobs::{Queue, Shape};
use demcal::store::{Backend, Store, StoreOptions};

#[derive(Args, Debug)]
pub struct WorkerArgs {
    /// The shared database (`postgres://user@host/db`); a SQLite path works on one machine only.
    #[arg(long, env = "DEMCAL_DB")]
    pub db: Option<String>,
    /// Threads of this worker's simulation pool (the job runs one at a time on all of them).
    #[arg(long, env = "DEMCAL_WORKER_THREADS", default_value_t = 1)]
    pub threads: usize,
    /// Claim only these job kinds (comma-separated, e.g. `repose,scene`); default any kind.
    #[arg(long, env = "DEMCAL_WORKER_KINDS", value_delimiter = ',')]
    pub kinds: Vec<String>,
    /// Exit after this many seconds with no job running and none to claim (Slurm pilots).
    #[arg(long, env = "DEMCAL_EXIT_WHEN_IDLE")]
    pub exit_when_idle: Option<f64>,
    /// A TOML file overlaying configs/default.toml (lease, heartbeat, crash cap, limits).
    #[arg(long, env = "DEMCAL_CONFIG")]
    pub config: Option<PathBuf>,
    /// Keep the lab simulations of `gap` jobs in this directory (as for `serve`).
    #[arg(long, env = "DEMCAL_SIM_CACHE")]
    pub sim_cache: Option<String>,
    /// Log as JSON lines instead of text.
    #[arg(long, env = "DEMCAL_JSON_LOGS")]
    pub json_logs: bool,
}

pub fn run(args: WorkerArgs) -> anyhow::Result<()> {
    anyhow::ensure!(
        (1..=1024).contains(&args.threads),
        "--threads {}: expected 1 to 1024",
        args.threads
    );
    if let Some(s) = args.exit_when_idle {
        anyhow::ensure!(
            s.is_finite() && s >= 0.0,
            "--exit-when-idle {s}: expected a number of seconds ≥ 0"
        );
    }
    let serve_args = super::serve::ServeArgs {
        db: args.db.clone(),
        config: args.config.clone(),
        sim_cache: args.sim_cache.clone(),
        json_logs: args.json_logs,
        ..Default::default()
    };
    let config = super::serve::resolve_config(&serve_args)?;
    super::serve::init_logging(config.server.json_logs);
    let registry = demcal::api::server::standard_registry(&config)?;
    let known: Vec<String> = registry.names().map(str::to_string).collect();
    for k in &args.kinds {
        anyhow::ensure!(
            known.contains(k),
            "--kinds: unknown kind {k:?}; expected some of {}",
            known.join(", ")
        );
    }
    let runtime = tokio::runtime::Builder::new_multi_thread()
        .enable_all()
        .build()?;
    runtime.block_on(async move {
        let url = config.server.database_url.clone();
        let store = Store::open(&StoreOptions::new(url.clone()))
            .await
            .with_context(|| format!("opening {url}"))?;
        if store.backend() == Backend::Sqlite {
            tracing::warn!("worker on a SQLite file: fine on one machine, not across machines");
        }
        let mut queue_config = config.queue.clone();
        queue_config.threads_per_job = args.threads;
        let shape = Shape {
            slots: 1,
            pool_threads: args.threads,
            kinds: (!args.kinds.is_empty()).then(|| args.kinds.clone()),
            exclusive: false,
        };
        let queue = Queue::with_shape(store.clone(), registry, queue_config, shape)?;
        queue.recover().await?;
        let (stop_tx, stop_rx) = watch::channel(false);
        let mut tasks = queue.spawn(stop_rx.clone());
        tasks.push(demcal::jobs::campaign::spawn_driver(
            queue.clone(),
            config.limits.clone(),
            config.server.campaign_poll_ms,
            stop_rx,
        ));
        info!(
            instance = queue.instance(),
            threads = args.threads,
            kinds = ?args.kinds,
            backend = store.backend().as_str(),
            "demcal worker started"
        );
        let idle_limit_ms = args.exit_when_idle.map(|s| (s * 1000.0) as i64);
        let idle = async {
            match idle_limit_ms {
                None => std::future::pending::<()>().await,
                Some(limit) => loop {
                    tokio::time::sleep(Duration::from_millis(200)).await;
                    if queue.idle_ms() >= limit {
                        info!(idle_s = limit as f64 / 1000.0, "idle; exiting");
                        return;
                    }
                },
            }
        };
        tokio::select! {
            _ = super::serve::shutdown_signal() => info!("signal; stopping"),
            _ = idle => {}
        }
        let _ = stop_tx.send(true);
        for t in tasks {
            let _ = t.await;
        }
        store.close().await;
        Ok(())
    })
}
