//! Onboard daemon library.
pub mod actor_loop;
pub mod bench;
pub mod cli;
pub mod daemon;
pub mod fly;
pub mod fly_grid;
pub mod latency;
pub mod policy;
pub mod trace;
pub mod weight_slot;
