//! `demcal serve` (also what `demcal` with no arguments runs) and `demcal token`.
//!
//! Settings: `configs/default.toml` (compiled in) ← `--config FILE` ← environment ← flags.

use std::path::PathBuf;

use anyhow::Context;
use clap::{Args, Subcommand};

use demcal::api::ServerConfig;
use demcal::store::{Role, Store, StoreOptions};

#[derive(Args, Default, Debug)]
pub struct ServeArgs {
    /// Address to listen on (default 127.0.0.1:8080).
    #[arg(long, env = "DEMCAL_BIND")]
    pub bind: Option<std::net::SocketAddr>,
    /// Database: a SQLite file path or sqlx URL (default ./demcal.db, created on first start), or
    /// a PostgreSQL URL (`postgres://user@host/db`) shared with `demcal worker`s.
    #[arg(long, env = "DEMCAL_DB")]
    pub db: Option<String>,
    /// Concurrent simulations (default: number of cores).
    #[arg(long, env = "DEMCAL_WORKERS")]
    pub workers: Option<usize>,
    /// A TOML file overlaying configs/default.toml (any subset of its keys).
    #[arg(long, env = "DEMCAL_CONFIG")]
    pub config: Option<PathBuf>,
    /// Keep the lab simulations of `gap` jobs in this directory and reuse them in later jobs.
    #[arg(long, env = "DEMCAL_SIM_CACHE")]
    pub sim_cache: Option<String>,
    /// Run no simulations here: serve the API (and drive campaigns) in front of a fleet of
    /// `demcal worker`s. (`--workers 0` means one worker per core.)
    #[arg(long, env = "DEMCAL_NO_LOCAL_WORKERS")]
    pub no_local_workers: bool,
    /// Log as JSON lines instead of text.
    #[arg(long, env = "DEMCAL_JSON_LOGS")]
    pub json_logs: bool,
    /// Serve a non-loopback address even though no API token exists.
    #[arg(long, env = "DEMCAL_ALLOW_UNAUTHENTICATED_REMOTE")]
    pub allow_unauthenticated_remote: bool,
}

/// The checked settings from defaults, the optional file, the environment and the flags.
pub fn resolve_config(args: &ServeArgs) -> anyhow::Result<ServerConfig> {
    let mut config = ServerConfig::defaults();
    if let Some(path) = &args.config {
        let text =
            std::fs::read_to_string(path).with_context(|| format!("reading {}", path.display()))?;
        config = config.overlay_toml(&text, &path.display().to_string())?;
    }
    if let Some(bind) = args.bind {
        config.server.bind = bind;
    }
    if let Some(db) = &args.db {
        config.server.database_url = db.clone();
    }
    if let Some(dir) = &args.sim_cache {
        config.server.sim_cache_dir = dir.clone();
    }
    if let Some(w) = args.workers {
        config.queue.workers = w;
    }
    if args.no_local_workers {
        config.queue.local_workers = false;
    }
    config.server.json_logs |= args.json_logs;
    config.auth.allow_unauthenticated_remote |= args.allow_unauthenticated_remote;
    if let Ok(secret) = std::env::var("DEMCAL_BOOTSTRAP_SECRET") {
        config.auth.bootstrap_secret = secret;
    }
    config.validate()?;
    Ok(config)
}

pub(crate) fn init_logging(json: bool) {
    let filter = tracing_subscriber::EnvFilter::try_from_default_env()
        .unwrap_or_else(|_| tracing_subscriber::EnvFilter::new("info,sqlx=warn"));
    let builder = tracing_subscriber::fmt()
        .with_env_filter(filter)
        .with_writer(std::io::stderr);
    let _ = if json {
        builder.json().try_init()
    } else {
        builder.try_init()
    };
}

pub fn run(args: ServeArgs) -> anyhow::Result<()> {
    let config = resolve_config(&args)?;
    init_logging(config.server.json_logs);
    let runtime = tokio::runtime::Builder::new_multi_thread()
        .enable_all()
        .build()?;
    runtime.block_on(async move {
        let listener = tokio::net::TcpListener::bind(config.server.bind)
            .await
            .with_context(|| format!("binding {}", config.server.bind))?;
        demcal::api::server::run(config, listener, shutdown_signal()).await?;
        Ok(())
    })
}

/// Resolves on Ctrl-C or SIGTERM.
pub(crate) async fn shutdown_signal() {
    let ctrl_c = async {
        let _ = tokio::signal::ctrl_c().await;
    };
    #[cfg(unix)]
    let term = async {
        match tokio::signal::unix::signal(tokio::signal::unix::SignalKind::terminate()) {
            Ok(mut s) => {
                s.recv().await;
            }
            Err(_) => std::future::pending::<()>().await,
        }
    };
    #[cfg(not(unix))]
    let term = std::future::pending::<()>();
    tokio::select! { _ = ctrl_c => {}, _ = term => {} }
}

#[derive(Args, Debug)]
pub struct TokenArgs {
    #[command(subcommand)]
    pub command: TokenCommand,
    /// Database (as for `demcal serve`).
    #[arg(long, env = "DEMCAL_DB", global = true)]
    pub db: Option<String>,
}

#[derive(Subcommand, Debug)]
pub enum TokenCommand {
    /// Create a token and print it (only its hash is stored).
    Create {
        /// read, submit or admin.
        #[arg(long)]
        role: String,
        /// A label for the token (who or what uses it).
        #[arg(long, default_value = "cli")]
        name: String,
    },
    /// List tokens (never their values).
    List,
    /// Revoke a token by id.
    Revoke { id: i64 },
}

pub fn token(args: TokenArgs) -> anyhow::Result<()> {
    let url = args
        .db
        .clone()
        .unwrap_or_else(|| ServerConfig::defaults().server.database_url);
    let runtime = tokio::runtime::Builder::new_current_thread()
        .enable_all()
        .build()?;
    runtime.block_on(async move {
        let store = Store::open(&StoreOptions::new(url.clone()))
            .await
            .with_context(|| format!("opening {url}"))?;
        match args.command {
            TokenCommand::Create { role, name } => {
                let role = Role::parse(&role)
                    .with_context(|| format!("--role {role:?}: expected read, submit or admin"))?;
                let (token, row) = store.create_token(&name, role).await?;
                eprintln!(
                    "created token {} ({}, role {}); it is shown only once:",
                    row.id,
                    row.name,
                    row.role.as_str()
                );
                println!("{token}");
            }
            TokenCommand::List => {
                for t in store.list_tokens().await? {
                    let state = if t.revoked_at.is_some() {
                        "revoked"
                    } else {
                        "active"
                    };
                    println!("{}\t{}\t{}\t{state}", t.id, t.role.as_str(), t.name);
                }
            }
            TokenCommand::Revoke { id } => {
                anyhow::ensure!(
                    store.revoke_token(id).await?,
                    "no active token with id {id}"
                );
                eprintln!("revoked token {id}");
            }
        }
        store.close().await;
        Ok(())
    })
}
