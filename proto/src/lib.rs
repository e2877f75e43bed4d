//! Wire types and transport.
