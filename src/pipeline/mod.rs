//! pipeline: the stages a run goes through, each a function from checked inputs to one output
//! written through [`crate::store`]. [`collect`] makes the SFA training frames, [`train_sfa`]
//! learns the slow features, [`observe`] turns a rendered frame into what a learner sees,
//! [`train_agent`] runs one learner to a log, and [`reproduce`] runs them all, skipping what is
//! up to date, with the agent runs as child processes. `eval` reads the logs and imports none
//! of this.

pub mod collect;
pub mod observe;
pub mod reproduce;
pub mod sweep;
pub mod train_agent;
pub mod train_sfa;
