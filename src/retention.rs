//! Retention: a background sweep deletes finished plans once they are older than
//! `--retain-finished-for`, in batches, exactly as `DELETE /plans/{id}` would, and
//! forgets Idempotency-Keys after 24 h (docs/service.md, "Retention").

use std::time::Duration;

use chrono::Utc;
use tokio::sync::{broadcast, watch};
use tracing::{info, warn};

use crate::store::Store;

/// Plans deleted per statement: each batch is one short write, so that writers (new
/// plans, workers' results) wait at most one batch.
pub const BATCH: u32 = 500;
/// How long an Idempotency-Key is kept when its plan is.
pub const KEY_TTL: Duration = Duration::from_secs(24 * 3600);
/// Longest pause between sweeps.
const MAX_PERIOD: Duration = Duration::from_secs(60);
/// Shortest pause between sweeps.
const MIN_PERIOD: Duration = Duration::from_millis(100);

/// How often the sweep runs for a retention: a quarter of it, within [0.1 s, 60 s], so
/// that a plan is swept at most a quarter of its retention (or a minute) late.
pub fn period(retain: Duration) -> Duration {
    (retain / 4).clamp(MIN_PERIOD, MAX_PERIOD)
}

/// How long finished plans are kept: a duration, or forever (`None`).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Retention(pub Option<Duration>);

/// Parses `--retain-finished-for`: `forever`, or a humantime duration (`30d`, `12h`,
/// `2s`, `1h 30m`) above 0.
pub fn parse_retention(text: &str) -> Result<Retention, String> {
    if text.trim().eq_ignore_ascii_case("forever") {
        return Ok(Retention(None));
    }
    let d = humantime::parse_duration(text.trim()).map_err(|e| e.to_string())?;
    if d.is_zero() {
        return Err("must be more than 0 (or `forever`)".into());
    }
    Ok(Retention(Some(d)))
}

/// One sweep: deletes every finished plan past `retain` (batch after batch), forgets old
/// keys, gives the space back, and tells the `Prefer: wait` readers of the deleted
/// plans. Returns how many plans were deleted.
pub async fn sweep_once(
    store: &Store,
    retain: Duration,
    finished: &broadcast::Sender<String>,
) -> crate::store::Result<u64> {
    let now = Utc::now();
    let mut swept = 0;
    loop {
        let ids = store.sweep(now, retain, BATCH).await?;
        swept += ids.len() as u64;
        metrics::counter!("amr_planner_plans_swept_total").increment(ids.len() as u64);
        let last = ids.len() < BATCH as usize;
        for id in ids {
            let _ = finished.send(id);
        }
        if last {
            break;
        }
        tokio::task::yield_now().await;
    }
    // Shifts that ended before `retain`, with their fleet plans (which the sweep above
    // leaves: they go with their shift).
    let ended_before = now - chrono::Duration::from_std(retain).unwrap_or(chrono::Duration::MAX);
    while store.sweep_shifts(ended_before, BATCH).await? == u64::from(BATCH) {
        tokio::task::yield_now().await;
    }
    let key_ttl = chrono::Duration::from_std(KEY_TTL.min(retain)).unwrap_or(chrono::Duration::MAX);
    store.forget_keys(now - key_ttl).await?;
    if swept > 0 {
        store.reclaim_space().await?;
    }
    Ok(swept)
}

/// Sweeps every [`period`] until `shutdown`. An outage is logged once, when it starts,
/// and once when it ends.
pub async fn sweep_loop(
    store: Store,
    retain: Duration,
    finished: broadcast::Sender<String>,
    mut shutdown: watch::Receiver<bool>,
) {
    let mut tick = tokio::time::interval(period(retain));
    tick.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Delay);
    let mut failing = false;
    loop {
        tokio::select! {
            _ = tick.tick() => {}
            _ = shutdown.changed() => return,
        }
        match sweep_once(&store, retain, &finished).await {
            Ok(swept) => {
                if failing {
                    info!("retention sweep works again");
                    failing = false;
                }
                if swept > 0 {
                    info!(swept, "retention sweep deleted finished plans");
                }
            }
            Err(e) if !failing => {
                warn!(error = %e, "retention sweep failed; retrying quietly until it works");
                failing = true;
            }
            Err(_) => {}
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn retention_parses_humantime_and_forever() {
        let days = |d: u64| Retention(Some(Duration::from_secs(d * 86_400)));
        assert_eq!(parse_retention("30d"), Ok(days(30)));
        assert_eq!(
            parse_retention("1h 30m"),
            Ok(Retention(Some(Duration::from_secs(5400))))
        );
        assert_eq!(
            parse_retention("2s"),
            Ok(Retention(Some(Duration::from_secs(2))))
        );
        assert_eq!(parse_retention("forever"), Ok(Retention(None)));
        assert_eq!(parse_retention("Forever"), Ok(Retention(None)));
        assert!(parse_retention("0s").is_err());
        assert!(parse_retention("soon").is_err());
        assert!(parse_retention("").is_err());
    }

    #[test]
    fn the_sweep_runs_a_quarter_of_the_retention_apart_within_bounds() {
        assert_eq!(period(Duration::from_secs(2)), Duration::from_millis(500));
        assert_eq!(period(Duration::from_millis(100)), MIN_PERIOD);
        assert_eq!(period(Duration::from_secs(30 * 86_400)), MAX_PERIOD);
    }
}
