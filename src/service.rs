//! The composition root: wires the configuration, the store, the subjects with their
//! engines ([`resources`]), the worker pool and the HTTP server together, and shuts them
//! down in order: stop accepting requests, let running solves finish within a bound,
//! leave queued jobs in the database.
//!
//! A subject's engine is a plain function registered here, as apalis registers a job's
//! handler: [`plan_engine`] and [`fleet_engine`]. Nothing under `store/` builds one.

use std::net::SocketAddr;
use std::sync::atomic::AtomicUsize;
use std::sync::Arc;
use std::time::Duration;

use anyhow::Context;
use axum::Router;
use hyper_util::rt::{TokioIo, TokioTimer};
use hyper_util::server::graceful::GracefulShutdown;
use hyper_util::service::TowerToHyperService;
use tokio::net::TcpListener;
use tokio::sync::{watch, Notify};
use tokio::task::JoinHandle;
use tracing::{debug, info, warn};

use crate::config::{Config, LogFormat};
use crate::http::auth::ApiKeys;
use crate::http::{self, AppState, Resources};
use crate::model::budget::Observer;
use crate::model::fleet::{FleetRequest, FleetResult};
use crate::model::SolveError;
use crate::store::{Engine, FleetPlans, Plans, Store};
use crate::vda5050::listener::{self, ListenerConfig};
use crate::worker::{self, WorkerContext};

/// Plan ids a slow `Prefer: wait` reader may fall behind by before it re-reads its plan
/// anyway (a lagging receiver is told so, and treats it as a wake-up).
const FINISHED_BACKLOG: usize = 1024;

/// A running service: its address, and the handle that stops it.
pub struct Service {
    addr: SocketAddr,
    shutdown: watch::Sender<bool>,
    task: JoinHandle<anyhow::Result<()>>,
}

impl Service {
    /// Opens the store, starts the workers and binds the listener; returns once the
    /// service accepts connections. `solve` is what each plan's job runs
    /// ([`plan_engine`]); every other subject runs its own engine ([`resources`]).
    pub async fn start(config: &Config, solve: Engine<Plans>) -> anyhow::Result<Service> {
        Service::start_with(config, resources(solve)).await
    }

    /// [`Service::start`] serving `resources`, each with its engine and its routes.
    pub async fn start_with(config: &Config, resources: Resources) -> anyhow::Result<Service> {
        let api_keys = config
            .api_keys_file
            .as_deref()
            .map(ApiKeys::load)
            .transpose()?
            .map(Arc::new);
        let webhooks = Arc::new(crate::webhooks::WebhookConfig::load(
            &config.webhook_allow_hosts,
            config.webhook_secret_file.as_deref(),
        )?);
        let instance = format!("{}-{}", std::process::id(), uuid::Uuid::new_v4().simple());
        // Before anything starts: a wrong --mqtt-url is a start-up error.
        let mqtt = ListenerConfig::from_config(config, &instance)?;
        let store = Store::connect_with(&config.database_url, config.max_connections)
            .await
            .with_context(|| format!("opening {}", config.database_url))?
            .with_kinds(resources.kinds());
        let listener = tokio::net::TcpListener::bind(config.bind)
            .await
            .with_context(|| format!("binding {}", config.bind))?;
        let addr = listener.local_addr()?;
        let (shutdown, shutdown_rx) = watch::channel(false);
        let wake = Arc::new(Notify::new());
        let alive = Arc::new(AtomicUsize::new(0));
        let progress = Arc::new(worker::ProgressBoard::default());
        let (finished, _) = tokio::sync::broadcast::channel(FINISHED_BACKLOG);
        let ctx = WorkerContext {
            store: store.clone(),
            wake: wake.clone(),
            lease: config.lease(),
            instance,
            alive: alive.clone(),
            progress: progress.clone(),
            finished: finished.clone(),
        };
        let mut workers = worker::spawn(ctx, config.worker_count(), shutdown_rx.clone());
        spawn_loops(
            &mut workers,
            Loops {
                store: &store,
                wake: &wake,
                finished: &finished,
                webhooks: &webhooks,
                config,
                mqtt,
            },
            &shutdown_rx,
        );
        let store_backend = store.backend_name();
        let state = AppState {
            store,
            wake,
            queue_capacity: config.queue_capacity,
            workers_alive: alive,
            shutting_down: shutdown_rx.clone(),
            metrics: http::ops::metrics_handle(),
            limits: config.limits(),
            api_keys: api_keys.clone(),
            progress,
            finished,
            webhooks,
        };
        let app = http::app(state, &resources);
        let grace = config.shutdown_grace();
        let header_read_timeout = config.limits().header_read_timeout;
        let mut stop = shutdown_rx;
        info!(
            %addr,
            workers = config.worker_count(),
            database = store_backend,
            api_keys = api_keys.as_ref().map_or(0, |k| k.len()),
            "listening"
        );
        let task = tokio::spawn(async move {
            let stopping = async move {
                let _ = stop.wait_for(|s| *s).await;
            };
            serve_http(listener, app, header_read_timeout, stopping).await;
            let drained = tokio::time::timeout(grace, async {
                while workers.join_next().await.is_some() {}
            })
            .await;
            if drained.is_err() {
                warn!(
                    grace_s = grace.as_secs(),
                    "solves still running at the end of the grace period; their jobs will be requeued"
                );
                workers.abort_all();
            }
            info!("stopped");
            Ok(())
        });
        Ok(Service {
            addr,
            shutdown,
            task,
        })
    }

    /// The address the service listens on (the real port when bound to port 0).
    pub fn addr(&self) -> SocketAddr {
        self.addr
    }

    /// Stops accepting requests, waits for running solves (within the grace period)
    /// and returns when everything has stopped.
    pub async fn shutdown(self) -> anyhow::Result<()> {
        let _ = self.shutdown.send(true);
        self.task.await.context("service task")?
    }
}

/// Serves `app` on `listener` until `stop` completes, then lets every open
/// connection finish its request in flight. `axum::serve` does the same but sets no
/// timer, which leaves hyper's HTTP/1 header read timeout off; here a client must
/// send a request's line and headers within `header_read_timeout` (on a new or a
/// kept-alive connection), or its connection is closed.
async fn serve_http(
    listener: TcpListener,
    app: Router,
    header_read_timeout: Duration,
    stop: impl std::future::Future<Output = ()>,
) {
    let mut builder = hyper::server::conn::http1::Builder::new();
    builder
        .timer(TokioTimer::new())
        .header_read_timeout(header_read_timeout)
        // Room above the service's own header limits (`http::MAX_HEADER_BYTES`,
        // `http::MAX_HEADERS`), so that the service, not hyper, refuses oversized
        // headers, with a problem. Past these hyper answers its own bare 431.
        .max_buf_size(http::HYPER_MAX_BUF_BYTES)
        .max_headers(http::HYPER_MAX_HEADERS);
    let graceful = GracefulShutdown::new();
    tokio::pin!(stop);
    loop {
        let stream = tokio::select! {
            accepted = listener.accept() => match accepted {
                Ok((stream, _peer)) => stream,
                Err(e) => {
                    // Out of file descriptors and the like: wait instead of spinning.
                    warn!(error = %e, "accepting a connection failed; retrying in 1 s");
                    tokio::time::sleep(Duration::from_secs(1)).await;
                    continue;
                }
            },
            () = &mut stop => break,
        };
        let service = TowerToHyperService::new(app.clone());
        let connection = graceful.watch(builder.serve_connection(TokioIo::new(stream), service));
        tokio::spawn(async move {
            if let Err(e) = connection.await {
                debug!(error = %e, "connection ended with an error");
            }
        });
    }
    drop(listener);
    graceful.shutdown().await;
}

/// Every subject the service serves, each with its engine, plans solved by `solve`
/// ([`plan_engine`] in the service, something slower or failing in tests): the one
/// place a subject is registered, one line each.
pub fn resources(solve: Engine<Plans>) -> Resources {
    Resources::default()
        .with::<Plans>(solve)
        .with::<FleetPlans>(fleet_engine())
}

/// A plan's engine: the pure solve, [`crate::model::solve_observed`].
pub fn plan_engine() -> Engine<Plans> {
    Arc::new(crate::model::solve_observed)
}

/// A fleet plan's engine: [`crate::model::fleet::solve_fleet_observed`]; every valid
/// fleet request has a plan (docs/fleet.md §5).
pub fn fleet_engine() -> Engine<FleetPlans> {
    fn solve(request: &FleetRequest, observer: Observer) -> Result<FleetResult, SolveError> {
        Ok(crate::model::fleet::solve_fleet_observed(request, observer))
    }
    Arc::new(solve)
}

/// Runs the service until SIGTERM or Ctrl-C, then shuts it down gracefully.
pub async fn serve(config: Config) -> anyhow::Result<()> {
    let service = Service::start(&config, plan_engine()).await?;
    shutdown_signal().await;
    info!("shutdown signal received");
    service.shutdown().await
}

async fn shutdown_signal() {
    let ctrl_c = async {
        if tokio::signal::ctrl_c().await.is_err() {
            std::future::pending::<()>().await;
        }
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
    tokio::select! {
        _ = ctrl_c => {}
        _ = term => {}
    }
}

/// Installs the global tracing subscriber: `RUST_LOG` filters (default `info`), and
/// `format` picks text or JSON lines.
pub fn init_tracing(format: LogFormat) {
    let filter = tracing_subscriber::EnvFilter::try_from_default_env()
        .unwrap_or_else(|_| tracing_subscriber::EnvFilter::new("info"));
    let builder = tracing_subscriber::fmt()
        .with_env_filter(filter)
        .with_ansi(std::io::IsTerminal::is_terminal(&std::io::stdout()));
    let _ = match format {
        LogFormat::Text => builder.try_init(),
        LogFormat::Json => builder.json().flatten_event(true).try_init(),
    };
}

/// What the background loops of a service share.
struct Loops<'a> {
    store: &'a Store,
    wake: &'a Arc<Notify>,
    finished: &'a tokio::sync::broadcast::Sender<String>,
    webhooks: &'a Arc<crate::webhooks::WebhookConfig>,
    config: &'a Config,
    mqtt: Option<ListenerConfig>,
}

/// Spawns a service's loops beside its workers (they stop with them): the relay of
/// other replicas' wake-ups, the shifts' clock, webhook delivery, the VDA 5050
/// listener (with a broker) and retention (when finished subjects are not kept forever).
fn spawn_loops(
    workers: &mut tokio::task::JoinSet<()>,
    l: Loops<'_>,
    shutdown: &watch::Receiver<bool>,
) {
    // Other replicas' enqueues and finishes wake this one's workers and waiters.
    workers.spawn({
        let (store, wake, finished, stop) = (
            l.store.clone(),
            l.wake.clone(),
            l.finished.clone(),
            shutdown.clone(),
        );
        async move { store.relay(wake, finished, stop).await }
    });
    // Every replica ticks every active shift; the row lock makes one tick count.
    workers.spawn(crate::shifts::tick_loop(
        l.store.clone(),
        l.wake.clone(),
        l.config.vda5050_stale_after().as_secs_f64(),
        shutdown.clone(),
    ));
    workers.spawn(crate::webhooks::delivery_loop(
        l.store.clone(),
        l.webhooks.clone(),
        l.finished.clone(),
        shutdown.clone(),
    ));
    // The VDA 5050 listener, with a broker only; it stops with the workers.
    if let Some(mqtt) = l.mqtt {
        workers.spawn(listener::run(mqtt, l.store.clone(), shutdown.clone()));
    }
    if let Some(retain) = l.config.retain_finished_for.0 {
        workers.spawn(crate::retention::sweep_loop(
            l.store.clone(),
            retain,
            l.finished.clone(),
            shutdown.clone(),
        ));
    }
}
