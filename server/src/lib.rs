//! Edge server library.
