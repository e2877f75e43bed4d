//! Edge server library: the CG-SAC learner (paper §IV-B, Algorithm 1) on tch / libtorch.
//!
//! * [`config`]: [`config::LearnerConfig`], the paper's hyper-parameters;
//! * [`nets`]: squashed-Gaussian actor and twin critics, flat parameter buffers;
//! * [`optim`]: Adam on flat tensors (checkpointable moments);
//! * [`replay`]: FIFO replay ring and Reverb-style rate limiter;
//! * [`learner`]: the [`learner::Learner`] trait, [`learner::Sac`] (SAC / CG-SAC) and
//!   [`learner::Td3`] (TD3, and DDPG with its changes off);
//! * [`core`]: [`core::LearnerCore`], the loop the transport drives;
//! * [`weights`]: actor → `proto::ActorWeights` and the onboard safetensors file;
//! * [`checkpoint`]: atomic checkpoints and resume;
//! * [`bench`]: `server bench`, learner updates/s against PyTorch from Python;
//! * [`train`]: `server train`, CG-SAC through live onboard daemons over the edge link;
//! * [`report`]: `server report`, the paper's evaluation tables and pictures from the flights.

pub mod bench;
pub mod checkpoint;
pub mod cli;
pub mod config;
pub mod core;
pub mod curves;
pub mod demos;
pub mod doctor;
pub mod frontier;
pub mod learner;
pub mod nets;
pub mod optim;
pub mod replay;
pub mod report;
pub mod rng;
pub mod seeds;
pub mod train;
pub mod validation;
pub mod weights;
pub mod yardstick;
