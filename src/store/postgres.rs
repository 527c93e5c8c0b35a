//! The PostgreSQL backend's connections: any number of replicas share one queue.
//! Its statements are the store's, written once (`dialect.rs` says how they are sent
//! here: numbered placeholders, `TIMESTAMPTZ` times, row locks, an advisory lock for
//! enqueues, and NOTIFY).
//!
//! Each commit that queues a job notifies [`Channel::Queued`], each that ends or
//! deletes a plan notifies [`Channel::Finished`] with its id; [`relay`] turns those into
//! the wake-ups the workers, `Prefer: wait` and the webhook loop of this replica sleep
//! on. NOTIFY is delivered at commit, so a woken worker finds the job.

use std::str::FromStr;
use std::sync::Arc;
use std::time::Duration;

use chrono::{DateTime, Utc};
use sqlx::postgres::{PgConnectOptions, PgListener, PgPool, PgPoolOptions, PgRow};
use sqlx::Row;
use tokio::sync::{broadcast, watch, Notify};
use tracing::{info, warn};

use super::dialect::{Channel, Db};
use super::rows::StoredRow;
use super::{Outage, Result};

/// How long a caller waits for a pooled connection (including connecting) before the
/// request is answered 503: well under the HTTP request timeout.
const ACQUIRE_TIMEOUT: Duration = Duration::from_secs(3);

/// How long the relay waits before it connects again after losing its connection.
const RELISTEN_AFTER: Duration = Duration::from_secs(1);

/// Opens a pool of `max_connections` to the database of `url`, and applies the
/// migrations; also returns the one-connection pool that [`relay`] listens on, apart
/// from the requests' and workers' connections.
pub(super) async fn connect(url: &str, max_connections: u32) -> Result<(Db, PgPool)> {
    let options = PgConnectOptions::from_str(url)?.application_name("amr-planner");
    let listen_pool = PgPoolOptions::new()
        .max_connections(1)
        .acquire_timeout(ACQUIRE_TIMEOUT)
        .connect_lazy_with(options.clone());
    let pool = PgPoolOptions::new()
        .max_connections(max_connections)
        .acquire_timeout(ACQUIRE_TIMEOUT)
        // A connection that died with its server (a restart, a failover) is found
        // out before it is handed to a caller, and replaced.
        .test_before_acquire(true)
        .connect_with(options)
        .await?;
    // sqlx holds an advisory lock while it migrates, so replicas that start
    // together apply each migration once.
    sqlx::migrate!("./migrations/postgres").run(&pool).await?;
    Ok((Db::Postgres(pool), listen_pool))
}

/// Relays this database's notifications to the replica's own wake-ups until
/// `shutdown`: a queued job wakes a worker, a finished plan is sent on `finished`.
/// The connection is re-opened whenever it is lost; since notifications sent
/// meanwhile are gone, every worker is woken then, and the workers' slow poll
/// covers the rest.
pub(super) async fn relay(
    listen_pool: &PgPool,
    wake: Arc<Notify>,
    finished: broadcast::Sender<String>,
    mut shutdown: watch::Receiver<bool>,
) {
    // Whether a connection was had and lost, or could not be had: the next one to
    // work then wakes every worker, for the notifications missed meanwhile.
    let mut lost = false;
    while !*shutdown.borrow() {
        let listening = async {
            let mut listener = PgListener::connect_with(listen_pool).await?;
            listener
                .listen_all([Channel::Queued.name(), Channel::Finished.name()])
                .await?;
            Ok::<_, sqlx::Error>(listener)
        };
        let listener = tokio::select! {
            l = listening => l,
            _ = shutdown.changed() => return,
        };
        match listener {
            Ok(mut listener) => {
                if lost {
                    info!("listening for notifications again");
                    wake_every_worker(&wake);
                }
                let e = tokio::select! {
                    e = forward(&mut listener, &wake, &finished) => e,
                    _ = shutdown.changed() => return,
                };
                warn!(error = %e, "lost the notification connection; reconnecting");
                lost = true;
            }
            Err(e) if !lost => {
                warn!(error = %e, "cannot listen for notifications; retrying");
                lost = true;
            }
            Err(_) => {}
        }
        tokio::select! {
            _ = tokio::time::sleep(RELISTEN_AFTER) => {}
            _ = shutdown.changed() => return,
        }
    }
}

/// Relays `listener`'s notifications until its connection fails for good: a queued
/// job wakes a worker, a finished plan is sent on `finished`.
async fn forward(
    listener: &mut PgListener,
    wake: &Notify,
    finished: &broadcast::Sender<String>,
) -> sqlx::Error {
    loop {
        match listener.try_recv().await {
            Ok(Some(n)) => {
                let queued = n.channel() == Channel::Queued.name();
                let channel = if queued { "queued" } else { "finished" };
                metrics::counter!("amr_planner_notifications_total", "channel" => channel)
                    .increment(1);
                if queued {
                    wake.notify_one();
                } else {
                    let _ = finished.send(n.payload().to_string());
                }
            }
            // The connection was lost and is opened again at the next call:
            // notifications sent meanwhile are gone.
            Ok(None) => wake_every_worker(wake),
            Err(e) => return e,
        }
    }
}

/// Wakes every idle worker, and the next to go idle.
fn wake_every_worker(wake: &Notify) {
    wake.notify_waiters();
    wake.notify_one();
}

impl StoredRow for PgRow {
    super::columns::stored_row_accessors!();

    fn opt_time(&self, col: &str) -> Result<Option<DateTime<Utc>>> {
        Ok(self.try_get(col)?)
    }
}

/// The outage a PostgreSQL error reports, by its SQLSTATE
/// (<https://www.postgresql.org/docs/15/errcodes-appendix.html>), if it is one.
pub(super) fn outage(code: &str) -> Option<Outage> {
    match code {
        // disk_full; insufficient_resources and out_of_memory clear by themselves.
        "53100" => Some(Outage::DiskFull),
        // too_many_connections, and the server shutting down, crashed or starting up.
        "53300" | "57P01" | "57P02" | "57P03" => Some(Outage::Unreachable),
        // read_only_sql_transaction: a standby, or default_transaction_read_only.
        "25006" => Some(Outage::ReadOnly),
        // serialization_failure, deadlock_detected, lock_not_available, query_canceled
        // (a statement or lock timeout).
        "40001" | "40P01" | "55P03" | "57014" => Some(Outage::Locked),
        _ if code.starts_with("08") => Some(Outage::Unreachable), // connection_exception
        _ if code.starts_with("53") => Some(Outage::Locked),
        _ => None,
    }
}
