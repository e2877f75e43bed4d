//! Edge server library.

pub mod doctor;
