//! Integration tests: one binary, one module per concern.
//!
//! | module | what it checks |
//! |---|---|
