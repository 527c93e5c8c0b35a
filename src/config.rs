//! The service's configuration: one struct of clap flags, each with an env fallback.

use std::net::SocketAddr;
use std::num::NonZeroUsize;
use std::path::PathBuf;
use std::time::Duration;

/// Default of `--max-body-bytes`: 4 MiB, about 40 000 task groups of JSON, four times
/// what validation allows.
pub const DEFAULT_MAX_BODY_BYTES: usize = 4 * 1024 * 1024;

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

    /// Database URL: `sqlite://FILE` (the embedded default; the file is created if
    /// missing; one process only) or `postgres://USER:PASSWORD@HOST:PORT/DB` (any number
    /// of replicas on one database; docs/deploy.md).
    #[arg(
        long,
        env = "AMR_PLANNER_DATABASE_URL",
        default_value = "sqlite://amr-planner.db"
    )]
    pub database_url: String,

    /// Most connections this process opens to the database (its pool); PostgreSQL's
    /// `max_connections` must cover every replica's, plus one each for notifications.
    #[arg(long, env = "AMR_PLANNER_MAX_CONNECTIONS", default_value_t = crate::store::DEFAULT_MAX_CONNECTIONS, value_parser = clap::value_parser!(u32).range(1..=1000))]
    pub max_connections: u32,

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
    /// still running then are requeued once their lease expires (by the next start, or
    /// on PostgreSQL by any replica).
    #[arg(long, env = "AMR_PLANNER_SHUTDOWN_GRACE_S", default_value_t = 30)]
    pub shutdown_grace_s: u64,

    /// Largest request body accepted, in bytes; a larger one is answered 413.
    #[arg(long, env = "AMR_PLANNER_MAX_BODY_BYTES", default_value_t = DEFAULT_MAX_BODY_BYTES, value_parser = clap::builder::RangedU64ValueParser::<usize>::new().range(1..))]
    pub max_body_bytes: usize,

    /// Seconds a request may take, from its headers to its response (a slow body
    /// included); past it, the server answers 408.
    #[arg(long, env = "AMR_PLANNER_REQUEST_TIMEOUT_S", default_value_t = 30, value_parser = clap::value_parser!(u64).range(1..))]
    pub request_timeout_s: u64,

    /// Seconds a client has to send a request's line and headers (on a new or a
    /// kept-alive connection); past it, the connection is closed (slow-loris protection).
    #[arg(long, env = "AMR_PLANNER_HEADER_READ_TIMEOUT_S", default_value_t = 10, value_parser = clap::value_parser!(u64).range(1..))]
    pub header_read_timeout_s: u64,

    /// Longest solver time limit the server grants, in s (1 to 600); a plan asking
    /// for more is solved with this, and its `request.solver.time_limit_s` says so.
    #[arg(long, env = "AMR_PLANNER_MAX_SOLVE_TIME_S", default_value_t = 60, value_parser = clap::value_parser!(u64).range(1..=600))]
    pub max_solve_time_s: u64,

    /// File of API keys, one SHA-256 hex digest a line (`amr-planner hash-key` makes
    /// one); `#` comments and blank lines are allowed. When set, every `/plans` route
    /// needs `Authorization: Bearer KEY`. Unset (the default): no authentication.
    #[arg(long, env = "AMR_PLANNER_API_KEYS_FILE")]
    pub api_keys_file: Option<PathBuf>,

    /// How long finished plans (succeeded, failed, cancelled) are kept: a duration
    /// (`30d`, `12h`, `2s`, `1h 30m`) or `forever`. A background sweep deletes older
    /// ones, with everything stored with them. Idempotency-Keys are kept 24 h, or the
    /// retention if shorter.
    #[arg(long, env = "AMR_PLANNER_RETAIN_FINISHED_FOR", default_value = "30d",
          value_parser = crate::retention::parse_retention)]
    pub retain_finished_for: crate::retention::Retention,

    /// Webhook targets that may be called, comma-separated: `host` or `host:port`
    /// (https; port 443 when none is given), or `http://host:port` (plain http for that
    /// target only). Empty (the default): every `notify` is refused.
    #[arg(long, env = "AMR_PLANNER_WEBHOOK_ALLOW_HOSTS", value_delimiter = ',')]
    pub webhook_allow_hosts: Vec<String>,

    /// File of webhook secrets: lines `whsec_…` (for every allowed target) or
    /// `HOST[:PORT] whsec_…` (that target only; several sign together, for rotation).
    #[arg(long, env = "AMR_PLANNER_WEBHOOK_SECRET_FILE")]
    pub webhook_secret_file: Option<PathBuf>,

    /// The MQTT broker to hear the robots on, VDA 5050 2.1 (`mqtt://HOST:PORT`;
    /// docs/service.md "Robots"). Unset (the default): no listener, and live robots go
    /// `not_seen`.
    #[arg(long, env = "AMR_PLANNER_MQTT_URL")]
    pub mqtt_url: Option<String>,

    /// VDA 5050's `interfaceName`, the first level of the topics heard
    /// (`NAME/v2/+/+/state`, `…/connection`, `…/factsheet`).
    #[arg(long, env = "AMR_PLANNER_VDA5050_INTERFACE", default_value = "uagv")]
    pub vda5050_interface: String,

    /// Publish the shifts' charges to their robots as VDA 5050 `instantActions`
    /// (`startCharging`, `stopCharging`) for shifts with `dispatch.vda5050` true
    /// (docs/service.md "Telling the robots"). Needs `--mqtt-url`. Off by default: VDA
    /// 5050 assumes one master control per robot.
    #[arg(long, env = "AMR_PLANNER_VDA5050_PUBLISH", default_value_t = false,
          num_args = 0..=1, default_missing_value = "true", action = clap::ArgAction::Set)]
    pub vda5050_publish: bool,

    /// Seconds after which a robot's newest state (by the server's clock when it was
    /// received) is too old to plan from: the robot is not usable (`stale`). VDA 5050
    /// sends a state at least every 30 s.
    #[arg(long, env = "AMR_PLANNER_VDA5050_STALE_AFTER_S", default_value_t = 90, value_parser = clap::value_parser!(u64).range(1..))]
    pub vda5050_stale_after_s: u64,
}

/// The limits the HTTP layer enforces, from a [`Config`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Limits {
    /// Largest request body, in bytes (413).
    pub max_body_bytes: usize,
    /// Longest a request may take (408).
    pub request_timeout: Duration,
    /// Longest a client may take to send a request's line and headers.
    pub header_read_timeout: Duration,
    /// Longest solver time limit granted, in s.
    pub max_solve_time_s: f64,
    /// Seconds after which a robot's newest state is stale (`--vda5050-stale-after-s`):
    /// the robots' routes and live requests read it.
    pub vda5050_stale_after_s: f64,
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

    /// How old a robot's newest state may be and the robot still usable.
    pub fn vda5050_stale_after(&self) -> Duration {
        Duration::from_secs(self.vda5050_stale_after_s)
    }

    /// The request limits.
    pub fn limits(&self) -> Limits {
        Limits {
            max_body_bytes: self.max_body_bytes,
            request_timeout: Duration::from_secs(self.request_timeout_s),
            header_read_timeout: Duration::from_secs(self.header_read_timeout_s),
            max_solve_time_s: self.max_solve_time_s as f64,
            vda5050_stale_after_s: self.vda5050_stale_after_s as f64,
        }
    }
}
