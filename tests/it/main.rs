//! Integration tests: one binary, one module per concern.
//!
//! | module | what it checks |
//! |---|---|
//! | `no_libtorch` | `onboard` neither links nor depends on libtorch; `server` finds it without LD_LIBRARY_PATH |

mod no_libtorch;
