//! PostgreSQL for the tests: a fresh database per test on the machine's server (`DEMCAL_TEST_PG`,
//! default `postgres://postgres@127.0.0.1:5432/test`), dropped at the end, and a private server
//! (`initdb` + `pg_ctl` on a free port in a temporary directory) for tests that restart it.
//!
//! There is no silent skip: without a reachable server these tests fail, naming the variable to
//! set. `.ci/run` starts a server first where the machine has none.
#![allow(dead_code)]

use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::{Duration, Instant};

use sqlx::Connection;

/// The administrative URL: a database the tests connect to in order to create their own.
pub fn admin_url() -> String {
    std::env::var("DEMCAL_TEST_PG")
        .unwrap_or_else(|_| "postgres://postgres@127.0.0.1:5432/test".to_string())
}

/// `url` with its database name replaced by `db`.
fn with_database(url: &str, db: &str) -> String {
    let (base, query) = match url.split_once('?') {
        Some((b, q)) => (b, format!("?{q}")),
        None => (url, String::new()),
    };
    let cut = base.rfind('/').expect("a database URL has a path");
    format!("{}/{db}{query}", &base[..cut])
}

/// A database created for one test and dropped (with its connections) when this is dropped.
pub struct TestDb {
    pub url: String,
    admin: String,
    name: String,
}

impl TestDb {
    pub async fn create_on(admin: &str) -> TestDb {
        let name = format!("demcal_t_{}", uuid::Uuid::new_v4().simple());
        let mut conn = sqlx::PgConnection::connect(admin)
            .await
            .unwrap_or_else(|e| {
                panic!(
                    "PostgreSQL at {admin} is not reachable ({e}); start one \
                 (scripts/pg_local.sh, docs/scaling.md) or set DEMCAL_TEST_PG to a database URL"
                )
            });
        sqlx::query(&format!("CREATE DATABASE {name}"))
            .execute(&mut conn)
            .await
            .expect("CREATE DATABASE");
        conn.close().await.ok();
        TestDb {
            url: with_database(admin, &name),
            admin: admin.to_string(),
            name,
        }
    }

    pub async fn create() -> TestDb {
        Self::create_on(&admin_url()).await
    }

    /// Drop the database now (also done on drop, best effort).
    pub fn drop_now(&self) {
        let admin = self.admin.clone();
        let name = self.name.clone();
        // Drop runs outside any runtime (tests may be async); a thread of its own keeps it simple.
        let _ = std::thread::spawn(move || {
            let rt = tokio::runtime::Builder::new_current_thread()
                .enable_all()
                .build()
                .expect("runtime");
            rt.block_on(async move {
                if let Ok(mut c) = sqlx::PgConnection::connect(&admin).await {
                    let _ = sqlx::query(&format!("DROP DATABASE IF EXISTS {name} WITH (FORCE)"))
                        .execute(&mut c)
                        .await;
                }
            })
        })
        .join();
    }
}

impl Drop for TestDb {
    fn drop(&mut self) {
        self.drop_now();
    }
}

fn free_port() -> u16 {
    std::net::TcpListener::bind("127.0.0.1:0")
        .expect("bind")
        .local_addr()
        .expect("addr")
        .port()
}

/// Run a PostgreSQL tool, as the `postgres` user when we are root (the server refuses root).
fn pg_tool(tool: &str, args: &[&str]) -> std::process::Output {
    let is_root = unsafe { libc::geteuid() } == 0;
    let mut cmd = if is_root {
        let mut c = Command::new("runuser");
        c.args(["-u", "postgres", "--", tool]);
        c
    } else {
        Command::new(tool)
    };
    cmd.args(args)
        .output()
        .unwrap_or_else(|e| panic!("running {tool}: {e}"))
}

/// A private PostgreSQL server in a temporary directory, on its own port, so a test can restart
/// it without disturbing anyone else's server. Stopped on drop.
pub struct PrivatePg {
    pub port: u16,
    data: PathBuf,
    _dir: tempfile::TempDir,
}

impl PrivatePg {
    pub fn start() -> PrivatePg {
        let dir = tempfile::Builder::new()
            .prefix("demcal-pg-")
            .tempdir_in("/tmp")
            .expect("tempdir");
        let data = dir.path().join("data");
        std::fs::create_dir(&data).expect("mkdir");
        if unsafe { libc::geteuid() } == 0 {
            let st = Command::new("chown")
                .args(["-R", "postgres:postgres"])
                .arg(dir.path())
                .status()
                .expect("chown");
            assert!(
                st.success(),
                "chown of the private PostgreSQL directory failed"
            );
        }
        let out = pg_tool(
            "initdb",
            &[
                "-D",
                &data.display().to_string(),
                "-U",
                "postgres",
                "--auth=trust",
                "-E",
                "UTF8",
            ],
        );
        assert!(
            out.status.success(),
            "initdb failed: {}",
            String::from_utf8_lossy(&out.stderr)
        );
        let pg = PrivatePg {
            port: free_port(),
            data,
            _dir: dir,
        };
        pg.pg_ctl_start();
        pg
    }

    fn pg_ctl_start(&self) {
        let opts = format!(
            "-p {} -k {} -c listen_addresses=127.0.0.1 -c fsync=off",
            self.port,
            self._dir.path().display()
        );
        let log = self._dir.path().join("pg.log");
        let out = pg_tool(
            "pg_ctl",
            &[
                "-D",
                &self.data.display().to_string(),
                "-o",
                &opts,
                "-l",
                &log.display().to_string(),
                "-w",
                "start",
            ],
        );
        assert!(
            out.status.success(),
            "pg_ctl start failed: {} {}",
            String::from_utf8_lossy(&out.stdout),
            std::fs::read_to_string(&log).unwrap_or_default()
        );
    }

    /// The URL of its `postgres` database (for [`TestDb::create_on`]).
    pub fn admin_url(&self) -> String {
        format!("postgres://postgres@127.0.0.1:{}/postgres", self.port)
    }

    pub fn stop(&self) {
        let out = pg_tool(
            "pg_ctl",
            &[
                "-D",
                &self.data.display().to_string(),
                "-m",
                "fast",
                "-w",
                "stop",
            ],
        );
        assert!(
            out.status.success(),
            "pg_ctl stop failed: {}",
            String::from_utf8_lossy(&out.stderr)
        );
    }

    /// Stop the server (fast: open connections are cut), stay down for `down`, start again.
    pub fn restart(&self, down: Duration) {
        self.stop();
        std::thread::sleep(down);
        self.pg_ctl_start();
    }

    pub fn data_dir(&self) -> &Path {
        &self.data
    }
}

impl Drop for PrivatePg {
    fn drop(&mut self) {
        let _ = pg_tool(
            "pg_ctl",
            &[
                "-D",
                &self.data.display().to_string(),
                "-m",
                "immediate",
                "-w",
                "stop",
            ],
        );
    }
}

/// Poll `f` until it returns `Some`, or panic with `what` after `timeout`.
pub fn wait_for<T>(timeout: Duration, what: &str, mut f: impl FnMut() -> Option<T>) -> T {
    let t0 = Instant::now();
    loop {
        if let Some(v) = f() {
            return v;
        }
        assert!(
            t0.elapsed() < timeout,
            "timed out after {timeout:?}: {what}"
        );
        std::thread::sleep(Duration::from_millis(50));
    }
}
