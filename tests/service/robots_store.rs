//! The robots' store without a server (docs/service.md#robots): registration with a unique
//! identity, and the ingestion the VDA 5050 listener calls — a newer state wins, an
//! older or equal one is out of order, concurrent writers leave the newest, a
//! connection always applies in arrival order, and unknown robots are listed.

use chrono::{DateTime, Duration, TimeZone, Utc};

use crate::common::{Backend, TestDb};
use amr_planner::model::robot::RobotRegistration;
use amr_planner::store::{Registered, Store};
use amr_planner::vda5050::{
    BlockingType, ChargingActions, ConnectionReport, ConnectionState, FactsheetReport, Ingested,
    Report, RobotKey, StateReading, StateReport,
};

async fn store(backend: Backend) -> (Store, TestDb) {
    let db = TestDb::new(backend).await;
    (Store::connect(&db.url).await.unwrap(), db)
}

fn key(serial: &str) -> RobotKey {
    RobotKey {
        manufacturer: "acme".into(),
        serial_number: serial.into(),
    }
}

fn registration(serial: &str) -> RobotRegistration {
    serde_json::from_value(serde_json::json!({
        "vda5050": {"manufacturer": "acme", "serial_number": serial},
        "vehicle": {"capacity_ah": 100, "reserve_soc": 0.2},
    }))
    .unwrap()
}

/// A fixed instant plus `s` seconds (whole microseconds, as both backends keep them).
fn t(s: i64) -> DateTime<Utc> {
    Utc.with_ymd_and_hms(2026, 12, 24, 8, 0, 0).unwrap() + Duration::seconds(s)
}

fn state(serial: &str, header_id: u64, observed_at: DateTime<Utc>, soc: f64) -> Report {
    Report::State(StateReport {
        robot: key(serial),
        reading: StateReading {
            header_id,
            observed_at,
            soc,
            state_of_health_pct: Some(96.0),
            charging: false,
            driving: true,
            operating_mode: "AUTOMATIC".into(),
            fatal_errors: vec![],
        },
        action_states: vec![],
    })
}

fn connection(
    serial: &str,
    header_id: u64,
    observed_at: DateTime<Utc>,
    s: ConnectionState,
) -> Report {
    Report::Connection(ConnectionReport {
        robot: key(serial),
        header_id,
        observed_at,
        state: s,
    })
}

async fn soc_of(store: &Store, id: &str) -> f64 {
    store
        .get_robot(id)
        .await
        .unwrap()
        .unwrap()
        .state
        .unwrap()
        .reading
        .soc
}

async fn registered(store: &Store, id: &str, serial: &str) {
    let r = store
        .register_robot(id, &registration(serial))
        .await
        .unwrap();
    assert!(matches!(r, Registered::Created(_)), "{r:?}");
}

async fn registration_is_put_with_a_unique_identity(backend: Backend) {
    let (store, _db) = store(backend).await;
    registered(&store, "amr-01", "s1").await;
    let again = store
        .register_robot("amr-01", &registration("s1"))
        .await
        .unwrap();
    assert!(matches!(again, Registered::Replaced(_)), "{again:?}");
    let taken = store
        .register_robot("amr-02", &registration("s1"))
        .await
        .unwrap();
    assert_eq!(taken, Registered::IdentityTaken("amr-01".into()));
    registered(&store, "amr-02", "s2").await;
    registered(&store, "amr-03", "s3").await;

    let first = store.list_robots(2, None).await.unwrap();
    let ids: Vec<&str> = first.robots.iter().map(|r| r.id.as_str()).collect();
    assert_eq!(ids, ["amr-01", "amr-02"]);
    assert_eq!(first.next_after_id.as_deref(), Some("amr-02"));
    let rest = store.list_robots(2, Some("amr-02")).await.unwrap();
    assert_eq!(rest.robots.len(), 1);
    assert_eq!(rest.robots[0].id, "amr-03");
    assert_eq!(rest.next_after_id, None);

    let r = store.get_robot("amr-01").await.unwrap().unwrap();
    assert_eq!(r.key(), key("s1"));
    assert_eq!((r.state, r.connection, r.factsheet), (None, None, None));
    assert!(store.delete_robot("amr-01").await.unwrap());
    assert!(!store.delete_robot("amr-01").await.unwrap());
    assert!(store.get_robot("amr-01").await.unwrap().is_none());
    // Its identity is free again.
    registered(&store, "amr-04", "s1").await;
}

async fn a_newer_state_wins_and_an_older_or_equal_one_is_out_of_order(backend: Backend) {
    let (store, _db) = store(backend).await;
    registered(&store, "amr-01", "s1").await;
    let at = t(1000);
    assert_eq!(
        store
            .ingest(&state("s1", 5, t(10), 0.50), at)
            .await
            .unwrap(),
        Ingested::Accepted
    );
    assert_eq!(
        store
            .ingest(&state("s1", 6, t(20), 0.40), at)
            .await
            .unwrap(),
        Ingested::Accepted
    );
    assert_eq!(soc_of(&store, "amr-01").await, 0.40);
    // Older by timestamp (even with a higher header id), and equal on both: dropped.
    assert_eq!(
        store
            .ingest(&state("s1", 9, t(15), 0.90), at)
            .await
            .unwrap(),
        Ingested::OutOfOrder
    );
    assert_eq!(
        store
            .ingest(&state("s1", 6, t(20), 0.90), at)
            .await
            .unwrap(),
        Ingested::OutOfOrder
    );
    // The same timestamp, a lower header id: dropped; a higher one: kept.
    assert_eq!(
        store
            .ingest(&state("s1", 5, t(20), 0.90), at)
            .await
            .unwrap(),
        Ingested::OutOfOrder
    );
    assert_eq!(soc_of(&store, "amr-01").await, 0.40);
    assert_eq!(
        store
            .ingest(&state("s1", 7, t(20), 0.35), at)
            .await
            .unwrap(),
        Ingested::Accepted
    );

    let r = store.get_robot("amr-01").await.unwrap().unwrap();
    let live = r.state.unwrap();
    let s = &live.reading;
    assert_eq!(
        (s.soc, s.state_of_health_pct, s.header_id),
        (0.35, Some(96.0), 7)
    );
    assert_eq!((s.observed_at, live.received_at), (t(20), at));
    assert!(s.driving && !s.charging);
    assert_eq!(s.operating_mode, "AUTOMATIC");
}

/// Two writers, each with half of 200 states in an order of its own, leave the newest.
async fn concurrent_writers_leave_the_newest(backend: Backend) {
    let (store, _db) = store(backend).await;
    registered(&store, "amr-01", "s1").await;
    registered(&store, "amr-02", "s2").await;
    let states: Vec<(u64, f64)> = (1..=200).map(|i| (i, i as f64 / 1000.0)).collect();
    let writer = |store: Store, take_even: bool| {
        let mine: Vec<(u64, f64)> = states
            .iter()
            .copied()
            .filter(|(i, _)| (i % 2 == 0) == take_even)
            .rev()
            .collect();
        tokio::spawn(async move {
            for chunk in mine.chunks(7) {
                let batch: Vec<(Report, DateTime<Utc>)> = chunk
                    .iter()
                    .flat_map(|&(i, soc)| {
                        let at = t(i as i64);
                        [(state("s1", i, at, soc), at), (state("s2", i, at, soc), at)]
                    })
                    .collect();
                store.ingest_batch(&batch).await.unwrap();
            }
        })
    };
    let a = writer(store.clone(), true);
    let b = writer(store.clone(), false);
    a.await.unwrap();
    b.await.unwrap();
    for id in ["amr-01", "amr-02"] {
        let s = store.get_robot(id).await.unwrap().unwrap().state.unwrap();
        let s = s.reading;
        assert_eq!((s.header_id, s.soc, s.observed_at), (200, 0.2, t(200)));
    }
}

async fn a_connection_always_applies_in_arrival_order(backend: Backend) {
    let (store, _db) = store(backend).await;
    registered(&store, "amr-01", "s1").await;
    let online = connection("s1", 8, t(100), ConnectionState::Online);
    // The last will was made when the robot connected: its header is older.
    let will = connection("s1", 1, t(0), ConnectionState::ConnectionBroken);
    assert_eq!(
        store.ingest(&online, t(100)).await.unwrap(),
        Ingested::Accepted
    );
    assert_eq!(
        store.ingest(&will, t(101)).await.unwrap(),
        Ingested::Accepted
    );
    let c = store
        .get_robot("amr-01")
        .await
        .unwrap()
        .unwrap()
        .connection
        .unwrap();
    assert_eq!(
        (c.state, c.received_at),
        (ConnectionState::ConnectionBroken, t(101))
    );

    let factsheet = Report::Factsheet(FactsheetReport {
        robot: key("s1"),
        speed_min_mps: Some(0.3),
        speed_max_mps: Some(1.5),
        charging: ChargingActions {
            start: true,
            stop: true,
            blocking_type: BlockingType::Soft,
        },
    });
    assert_eq!(
        store.ingest(&factsheet, t(102)).await.unwrap(),
        Ingested::Accepted
    );
    let r = store.get_robot("amr-01").await.unwrap().unwrap();
    assert_eq!(
        r.charging_actions(),
        Some(ChargingActions {
            start: true,
            stop: true,
            blocking_type: BlockingType::Soft
        })
    );
    let f = r.factsheet.unwrap();
    assert_eq!(
        (f.speed_min_mps, f.speed_max_mps, f.received_at),
        (Some(0.3), Some(1.5), t(102))
    );

    store
        .record_invalid(&key("s1"), "batteryCharge 140 is outside [0, 100]", t(103))
        .await
        .unwrap();
    store
        .record_invalid(&key("nobody"), "not JSON", t(103))
        .await
        .unwrap();
    let r = store.get_robot("amr-01").await.unwrap().unwrap();
    assert_eq!(
        r.last_error.as_deref(),
        Some("batteryCharge 140 is outside [0, 100]")
    );
    assert_eq!(r.last_error_at, Some(t(103)));
}

async fn unknown_robots_are_unregistered_and_listed(backend: Backend) {
    let (store, _db) = store(backend).await;
    registered(&store, "amr-01", "s1").await;
    let batch = vec![
        (state("ghost-a", 1, t(1), 0.5), t(10)),
        (state("s1", 1, t(1), 0.5), t(10)),
        (
            connection("ghost-b", 1, t(1), ConnectionState::Online),
            t(11),
        ),
        (state("ghost-a", 2, t(2), 0.5), t(12)),
    ];
    let outcomes = store.ingest_batch(&batch).await.unwrap();
    assert_eq!(
        outcomes,
        [
            Ingested::Unregistered,
            Ingested::Accepted,
            Ingested::Unregistered,
            Ingested::Unregistered
        ]
    );
    let seen = store.unregistered(10).await.unwrap();
    let listed: Vec<(&str, u64, DateTime<Utc>, DateTime<Utc>)> = seen
        .iter()
        .map(|s| {
            (
                s.serial_number.as_str(),
                s.messages,
                s.first_seen_at,
                s.last_seen_at,
            )
        })
        .collect();
    assert_eq!(
        listed,
        [("ghost-a", 2, t(10), t(12)), ("ghost-b", 1, t(11), t(11))]
    );
    assert!(seen.iter().all(|s| s.manufacturer == "acme"));
    // Registering an identity takes it off the list.
    registered(&store, "amr-02", "ghost-a").await;
    let seen = store.unregistered(10).await.unwrap();
    assert_eq!(seen.len(), 1);
    assert_eq!(seen[0].serial_number, "ghost-b");
}

on_both_backends! {
    #[tokio::test]
    registration_is_put_with_a_unique_identity,
    #[tokio::test]
    a_newer_state_wins_and_an_older_or_equal_one_is_out_of_order,
    #[tokio::test(flavor = "multi_thread", worker_threads = 2)]
    concurrent_writers_leave_the_newest,
    #[tokio::test]
    a_connection_always_applies_in_arrival_order,
    #[tokio::test]
    unknown_robots_are_unregistered_and_listed,
}
