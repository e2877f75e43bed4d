//! Onboard daemon library.
pub mod trace;
