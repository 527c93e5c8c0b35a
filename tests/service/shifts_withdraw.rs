//! What a publishing shift does not send (docs/fleet.md §10), end to end over a real
//! mosquitto and simulated robots on both backends: a revision withdraws the unsent
//! messages of the plan it replaces (a charge the revision removes is never started,
//! the charges of the new plan are), and with `--vda5050-publish` off or
//! `dispatch.vda5050` false nothing is published at all.

use std::collections::BTreeSet;
use std::time::Duration;

use chrono::{DateTime, Utc};
use serde_json::{json, Value};

use super::shifts_publish::TOLERANCE_MS;
use super::shifts_publish::{check_heard, expected, get, shift_body, Expected, Rig};
use crate::common::vda5050_schema::load;
use crate::common::Backend;

/// Posts `body` to `path` of the rig's server; the status.
async fn post(rig: &Rig, path: &str, body: &Value) -> u16 {
    let http = rig.http();
    http.client
        .post(http.url(path))
        .header("content-type", "application/json")
        .body(body.to_string())
        .send()
        .await
        .unwrap()
        .status()
        .as_u16()
}

/// The outgoing record of `action_id` in `rendering`.
fn outgoing<'a>(rendering: &'a Value, action_id: &str) -> &'a Value {
    rendering["outgoing"]
        .as_array()
        .unwrap()
        .iter()
        .find(|o| o["action_id"] == action_id)
        .unwrap_or_else(|| panic!("no outgoing {action_id}: {rendering:#}"))
}

/// Revision 0 gives each robot a short drive and a charge at the end of the shift. Then
/// `amr-01` is given a second group, and the revision it causes plans a longer charge
/// for it, starting earlier: revision 0's charge of `amr-01` is withdrawn and never
/// starts, revision 1's does, each message at its time.
async fn a_revision_withdraws_the_unsent_messages(backend: Backend) {
    let mut rig = Rig::start(backend, 1, true).await;
    let starts_at = Utc::now() + chrono::TimeDelta::seconds(6);
    let mut body = shift_body(starts_at);
    body["replan"]["min_interval_s"] = json!(1);
    for group in body["task_groups"].as_array_mut().unwrap() {
        group["distance_m"] = json!(20);
    }
    let id = rig.create(&body).await;
    let before = rig.rendering_at(&id, 0).await;
    assert!(Utc::now() < starts_at, "planned too late for the test");
    let old = expected(&before);
    assert!(
        old.iter()
            .any(|e| e.robot == "amr-01" && e.action_type == "startCharging"),
        "amr-01 charges in revision 0: {before:#}"
    );
    // Into the shift, before any charge: one more group for amr-01.
    tokio::time::sleep((starts_at - Utc::now()).to_std().unwrap_or_default()).await;
    let more = json!({"task_groups": [
        {"id": "g3", "distance_m": 20, "release_s": 12, "robots": ["amr-01"]}
    ]});
    assert_eq!(
        post(&rig, &format!("/shifts/{id}/groups"), &more).await,
        202
    );
    let after = rig.rendering_at(&id, 1).await;
    let revised_at = Utc::now();
    let new = expected(&after);
    let new_ids: BTreeSet<&str> = new.iter().map(|e| e.action_id.as_str()).collect();
    let gone: Vec<&Expected> = old
        .iter()
        .filter(|e| !new_ids.contains(e.action_id.as_str()))
        .collect();
    assert!(
        gone.iter()
            .any(|e| e.robot == "amr-01" && e.action_type == "startCharging"),
        "revision 1 moves amr-01's charge: {before:#} {after:#}"
    );
    for e in &gone {
        assert!(e.send_at > revised_at, "{e:?} was due before the revision");
        assert_eq!(outgoing(&after, &e.action_id)["status"], "withdrawn");
    }
    assert!(
        new.iter()
            .any(|e| e.robot == "amr-01" && e.action_type == "startCharging"),
        "amr-01 still charges: {after:#}"
    );
    // Revision 1's messages arrive at their times; none of the withdrawn ones does.
    let schema = load("instantActions");
    let last = old.iter().chain(&new).map(|e| e.send_at).max().unwrap();
    let mut heard = BTreeSet::new();
    loop {
        let wait = (last - Utc::now()).to_std().unwrap_or_default() + Duration::from_secs(2);
        let Some(m) = rig.subscriber.next(wait).await else {
            break;
        };
        let message = check_heard(&m, &schema);
        let action_id = message["actions"][0]["actionId"].as_str().unwrap();
        let e = new
            .iter()
            .find(|e| e.action_id == action_id)
            .unwrap_or_else(|| panic!("not of revision 1: {message:#}"));
        let off = (m.at - e.send_at).num_milliseconds();
        assert!(off.abs() <= TOLERANCE_MS, "{off} ms off: {message:#}");
        assert!(heard.insert(action_id.to_string()), "twice: {message:#}");
    }
    assert_eq!(heard, new_ids.iter().map(|s| s.to_string()).collect());
    let end = get(rig.http(), &format!("/shifts/{id}/vda5050")).await;
    for e in &gone {
        assert_eq!(outgoing(&end, &e.action_id)["status"], "withdrawn");
    }
}

/// A shift whose messages nobody is to publish: `publish` is the server's flag,
/// `dispatch` the shift's `dispatch.vda5050`; one of the two is off. Nothing arrives
/// until well past the last message's time.
async fn silent(backend: Backend, publish: bool, dispatch: bool) {
    let mut rig = Rig::start(backend, 1, publish).await;
    let starts_at = Utc::now() + chrono::TimeDelta::seconds(6);
    let mut body = shift_body(starts_at);
    body["dispatch"]["vda5050"] = json!(dispatch);
    let id = rig.create(&body).await;
    let rendering = rig.rendering_at(&id, 0).await;
    let messages = expected(&rendering);
    assert!(!messages.is_empty(), "{rendering:#}");
    let last: DateTime<Utc> = messages.iter().map(|e| e.send_at).max().unwrap();
    let wait = (last - Utc::now()).to_std().unwrap_or_default() + Duration::from_secs(2);
    if let Some(m) = rig.subscriber.next(wait).await {
        panic!(
            "published with publish {publish}, dispatch {dispatch}: {}",
            String::from_utf8_lossy(&m.payload)
        );
    }
    let outgoing = get(rig.http(), &format!("/shifts/{id}/vda5050")).await["outgoing"].clone();
    let outgoing = outgoing.as_array().unwrap();
    if dispatch {
        assert!(
            outgoing.iter().all(|o| o["status"] != "sent"),
            "{outgoing:#?}"
        );
    } else {
        assert!(outgoing.is_empty(), "{outgoing:#?}");
    }
}

/// Neither a server without `--vda5050-publish` nor a shift with `dispatch.vda5050`
/// false publishes.
async fn nothing_is_published_unless_both_say_so(backend: Backend) {
    tokio::join!(silent(backend, false, true), silent(backend, true, false));
}

on_both_backends! {
    #[tokio::test(flavor = "multi_thread", worker_threads = 2)]
    a_revision_withdraws_the_unsent_messages,
    #[tokio::test(flavor = "multi_thread", worker_threads = 2)]
    nothing_is_published_unless_both_say_so,
}
