//! The project's tests beyond each crate's unit tests: one binary, one module per concern.
//! Run one module with `cargo test -p integration --test it <module>::`.
//!
//! | module | what it checks |
//! |---|---|
//! | `trace` | `onboard trace` writes spec §5 lines; bad input exits 2 with a message naming the problem |
//! | `onboard_daemon` | `onboard train` flies server weights, swaps at runtime, refuses stale updates, exits cleanly on SIGTERM |
//! | `training` | `server train` with a live `onboard train` (smoke profile): completes, swaps weights at runtime, resumes from its checkpoint, exports an actor that `onboard fly` flies; a free-running daemon against a UTD-0.05 learner keeps both moving for the whole budget and loses nothing; TD3, DDPG and PPO train through the daemon (PPO counting what it did not learn from) and export actors of their head that fly |
//! | `no_libtorch` | `onboard` neither links nor depends on libtorch; `server` finds it without LD_LIBRARY_PATH |
//! | `decode_arbitrary` | arbitrary and mutated bytes decode as every message without a panic; what decodes re-encodes to the same bytes (stable twin of `fuzz/`; `PROTO_FUZZ_CASES`) |
//! | `evaluation` | `deploy/evaluate.sh` (tiny: 3 test scenarios, 2 per sweep point) flies two seeds of one actor, a deterministic actor and the planner, and `server report` writes every table and picture; bad arguments are named before anything runs |
//! | `deploy_units` | the systemd units under `deploy/systemd/` parse with the binaries' own command lines and name profiles that validate |
//! | `front_door` | README.md is at most 300 lines and every relative link of README.md, docs/ and docs/research/ leads to a file; deploy scripts hold no Python, sed or awk; `server config` resolves an overlay with `--set` and names a bad key, value, profile or `--get` |
//! | `faults` | the real binaries under injected faults: a fresh `server train` after a `kill -9` of the last one gets all its episodes; a daemon held by a server that dies flies on, and takes a restarted server's versions (a new epoch); corrupted command and task frames and an unflyable task do not end `onboard train`; corrupted transition and summary frames do not end `server train`, which counts them |
//! | `learning_regression` | the SAC learner (`LearnerCore`, the onboard actor acting) beats the random policy by 50 points on the one-node task |
//! | `link` | server and onboard processes exchange every message kind over iceoryx2; either side survives the other's `kill -9` with every transition accounted for; another schema gets an error naming both versions; corrupted frames are refused; stale files never block a start |

mod common;
mod decode_arbitrary;
mod deploy_units;
mod evaluation;
mod faults;
mod front_door;
mod learning_regression;
mod link;
mod no_libtorch;
mod onboard_daemon;
mod trace;
mod training;
