//! The committed OpenAPI document is the one the code generates (issue 3, "must show" 7).
//! Regenerate it with `cargo run --release -- openapi > openapi/openapi.json`, or run
//! this test with UPDATE_OPENAPI=1.

use std::path::Path;

#[test]
fn committed_openapi_matches_the_code() {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("openapi/openapi.json");
    let generated = amr_planner::http::openapi_json();
    if std::env::var_os("UPDATE_OPENAPI").is_some() {
        std::fs::write(&path, &generated).unwrap();
    }
    let committed = std::fs::read_to_string(&path).unwrap_or_default();
    assert!(
        committed == generated,
        "openapi/openapi.json differs from the code; regenerate it with \
         `cargo run --release -- openapi > openapi/openapi.json`"
    );
    let doc: serde_json::Value = serde_json::from_str(&generated).unwrap();
    assert!(doc["openapi"].as_str().unwrap().starts_with("3.1"));
}

#[test]
fn the_binary_prints_the_same_document() {
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_amr-planner"))
        .arg("openapi")
        .output()
        .unwrap();
    assert!(out.status.success());
    assert_eq!(
        String::from_utf8(out.stdout).unwrap(),
        amr_planner::http::openapi_json()
    );
}
