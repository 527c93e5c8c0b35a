//! The tests of the pages for people (`/ui`): over plain HTTP, and in Debian's headless
//! Chromium through chromedriver on loopback. One crate; each file is a module, and the
//! service tests' helpers (`tests/common/`) are a plain module.

#[path = "../common/mod.rs"]
mod common;

mod browser;
pub mod pages;
pub mod shift_pages;
