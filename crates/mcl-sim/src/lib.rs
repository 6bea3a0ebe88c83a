//! The simulator, the article's experiments and the `mcl` command-line program.

pub mod experiments;
pub mod output;
pub mod plot;
pub mod real;
pub mod robot;
pub mod route_plan;
pub mod runner;
pub mod scenario;
pub mod snapshot;
pub mod stats;
