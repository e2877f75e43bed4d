//! Integration tests: one binary, one module per concern.
//!
//! | module | what it checks |
//! |---|---|
//! | `no_libtorch` | `onboard` neither links nor depends on libtorch; `server` finds it without LD_LIBRARY_PATH |
//! | `link` | server and onboard processes exchange every message kind over iceoryx2; either side survives the other's `kill -9` with every transition accounted for; another schema gets an error naming both versions; corrupted frames are refused; stale files never block a start |

mod link;
mod no_libtorch;
