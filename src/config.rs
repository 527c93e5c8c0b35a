//! The service's configuration: one struct of clap flags, each with an env fallback.

use std::net::SocketAddr;
use std::num::NonZeroUsize;
use std::time::Duration;

/// How log lines are written.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum LogFormat {
    /// Human-readable lines.
    Text,
    /// One JSON object per line, for log shippers.
    Json,
}

/// Flags of `amr-planner serve` (also what a bare `amr-planner` runs).
#[derive(Debug, Clone, clap::Args)]
pub struct Config {
    /// Address to listen on. Port 0 picks a free port.
    #[arg(long, env = "AMR_PLANNER_BIND", default_value = "127.0.0.1:8080")]
    pub bind: SocketAddr,

    /// Database URL; a SQLite file is created if missing.
    #[arg(
        long,
        env = "AMR_PLANNER_DATABASE_URL",
        default_value = "sqlite://amr-planner.db"
    )]
    pub database_url: String,

    /// Solver workers, each solving one plan at a time. Default: the number of cores.
    #[arg(long, env = "AMR_PLANNER_WORKERS")]
    pub workers: Option<NonZeroUsize>,

    /// Most queued plans; past it, POST /plans answers 503 with Retry-After.
    #[arg(long, env = "AMR_PLANNER_QUEUE_CAPACITY", default_value_t = 10_000)]
    pub queue_capacity: u64,

    /// Log format.
    #[arg(
        long,
        env = "AMR_PLANNER_LOG_FORMAT",
        value_enum,
        default_value = "text"
    )]
    pub log_format: LogFormat,

    /// Seconds a worker's lease on a job lasts without a heartbeat. A job whose worker
    /// died goes back to the queue this long after its last heartbeat.
    #[arg(long, env = "AMR_PLANNER_LEASE_S", default_value_t = 30, value_parser = clap::value_parser!(u64).range(1..))]
    pub lease_s: u64,

    /// Seconds that running solves may take to finish after SIGTERM or Ctrl-C; jobs
    /// still running then are requeued by the next start.
    #[arg(long, env = "AMR_PLANNER_SHUTDOWN_GRACE_S", default_value_t = 30)]
    pub shutdown_grace_s: u64,
}

impl Config {
    /// The configuration from the defaults above and the `AMR_PLANNER_*` environment,
    /// as a bare `amr-planner` would see it (tests and embedders then set fields).
    pub fn from_env() -> Config {
        #[derive(clap::Parser)]
        struct Flags {
            #[command(flatten)]
            config: Config,
        }
        <Flags as clap::Parser>::parse_from(["amr-planner"]).config
    }

    /// Number of workers: the flag, or the number of cores.
    pub fn worker_count(&self) -> usize {
        self.workers
            .or_else(|| std::thread::available_parallelism().ok())
            .map_or(1, NonZeroUsize::get)
    }

    /// The lease as a duration.
    pub fn lease(&self) -> Duration {
        Duration::from_secs(self.lease_s)
    }

    /// The shutdown bound as a duration.
    pub fn shutdown_grace(&self) -> Duration {
        Duration::from_secs(self.shutdown_grace_s)
    }
}
