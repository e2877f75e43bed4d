//! Onboard daemon library.
