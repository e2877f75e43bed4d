//! Integration tests: one binary, one module per concern.
//!
//! | module | what it checks |
//! |---|---|
//! | `trace` | `onboard trace` writes spec §5 lines; bad input exits 2 with a message naming the problem |
//! | `onboard_daemon` | `onboard train` flies server weights, swaps at runtime, refuses stale updates, exits cleanly on SIGTERM |
//! | `training` | `server train` with a live `onboard train` (smoke profile): completes, swaps weights at runtime, resumes from its checkpoint, exports an actor that `onboard fly` flies; a free-running daemon against a UTD-0.05 learner keeps both moving for the whole budget and loses nothing |
//! | `no_libtorch` | `onboard` neither links nor depends on libtorch; `server` finds it without LD_LIBRARY_PATH |
//! | `link` | server and onboard processes exchange every message kind over iceoryx2; either side survives the other's `kill -9` with every transition accounted for; another schema gets an error naming both versions; corrupted frames are refused; stale files never block a start |

mod link;
mod no_libtorch;
mod onboard_daemon;
mod trace;
mod training;
