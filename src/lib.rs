//! # sfa-icac
//!
//! Learning visually guided reaching from raw pixels with hierarchical Slow Feature Analysis and
//! an Intrinsically motivated Continuous Actor-Critic, after Hafez, Kerzel, Weber and Wermter,
//! "Slowness-based neural visuomotor control with an Intrinsically motivated Continuous
//! Actor-Critic" (ESANN 2018).
//!
//! Data flows one way: [`sim`] (the arm) -> [`render`] (64x64 frames) -> `sfa` (slow features)
//! -> `agent` (CACLA / ICAC / random) -> [`log`] (MCAP) -> `eval` (Table 1, Fig. 2).
//! [`pipeline`] holds the stages (collect, train-sfa, train-agent, reproduce) that run them and
//! write through [`store`]; [`config`] holds every value of a run; [`cli`] is the command line.
#![warn(missing_docs)]

pub mod agent;
pub mod cli;
pub mod config;
pub mod env;
pub mod eval;
pub mod log;
pub mod pipeline;
pub mod provenance;
pub mod render;
pub mod seed;
pub mod sfa;
pub mod sim;
pub mod store;
pub mod task;
