//! Helpers for the integration tests live here (paths to built binaries, watchdogs).
pub mod examples_util;
