//! The error of building or running a scenario: what was being done, and why it failed.

use std::fmt;
use thiserror::Error;

/// Why a scenario could not be built or run. The message names what was being done (`laser model`, `step 12`,
/// `loading map office2.yaml`) and the cause follows as the error's source, so `{:#}` in anyhow or a walk over
/// [`std::error::Error::source`] prints the whole chain.
#[derive(Debug, Error)]
pub enum ScenarioError {
    /// A step of building or running failed for a reason reported by another crate (an invalid parameter, a map
    /// file that does not read, a filter step that refused its input).
    #[error("{what}")]
    Failed {
        /// What was being done.
        what: String,
        /// The cause.
        #[source]
        source: Box<dyn std::error::Error + Send + Sync + 'static>,
    },
    /// A configuration or a result that makes no sense, described in words.
    #[error("{0}")]
    Invalid(String),
}

/// The scenarios' result type.
pub type Result<T, E = ScenarioError> = std::result::Result<T, E>;

/// Attaches what was being done to a failure (`.context("laser model")?`).
pub trait Context<T> {
    /// The failure as a [`ScenarioError`] saying what was being done.
    fn context(self, what: impl fmt::Display) -> Result<T>;
    /// [`Context::context`] with a description built only on failure.
    fn with_context<D: fmt::Display>(self, what: impl FnOnce() -> D) -> Result<T>;
}

impl<T, E: std::error::Error + Send + Sync + 'static> Context<T> for std::result::Result<T, E> {
    fn context(self, what: impl fmt::Display) -> Result<T> {
        self.map_err(|e| ScenarioError::Failed { what: what.to_string(), source: Box::new(e) })
    }
    fn with_context<D: fmt::Display>(self, what: impl FnOnce() -> D) -> Result<T> {
        self.map_err(|e| ScenarioError::Failed { what: what().to_string(), source: Box::new(e) })
    }
}

impl<T> Context<T> for Option<T> {
    fn context(self, what: impl fmt::Display) -> Result<T> {
        self.ok_or_else(|| ScenarioError::Invalid(what.to_string()))
    }
    fn with_context<D: fmt::Display>(self, what: impl FnOnce() -> D) -> Result<T> {
        self.ok_or_else(|| ScenarioError::Invalid(what().to_string()))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_chain_names_what_failed_and_why() {
        let parse: std::result::Result<f64, _> = "x".parse::<f64>();
        let e = parse.context("noise level").unwrap_err();
        assert_eq!(e.to_string(), "noise level");
        assert_eq!(std::error::Error::source(&e).map(|s| s.to_string()).as_deref(), Some("invalid float literal"));
        let none: Option<u8> = None;
        assert_eq!(none.with_context(|| format!("step {}", 3)).unwrap_err().to_string(), "step 3");
    }
}
