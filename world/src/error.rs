use std::path::PathBuf;

/// Errors of the world-model crate.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum Error {
    /// A PDDL or plan file is malformed or inconsistent with its domain; points at the token.
    #[error("{file}:{line}:{column}: {message}")]
    Parse {
        /// File name (or `<string>` for text given directly).
        file: String,
        /// One-based line.
        line: usize,
        /// One-based column (in characters).
        column: usize,
        /// What was expected and what was found.
        message: String,
    },
    /// Reading a file failed.
    #[error("{}: {source}", path.display())]
    Io {
        /// The file.
        path: PathBuf,
        /// The underlying error.
        source: std::io::Error,
    },
    /// A ground atom or action given to the library does not fit the domain and problem.
    #[error("{what} {found}: {reason}")]
    Invalid {
        /// What was given ("atom", "action", "goal literal", ...).
        what: &'static str,
        /// The item as written.
        found: String,
        /// Why it does not fit.
        reason: String,
    },
    /// No robot's competency library contains the action of a plan step (rule 17).
    #[error("step {step} ({action}): no robot can execute {schema}; libraries: {libraries}")]
    NoCompetentRobot {
        /// Zero-based plan step.
        step: usize,
        /// The ground action.
        action: String,
        /// Its schema name.
        schema: String,
        /// The competency libraries, as `robot: a, b, ...; ...`.
        libraries: String,
    },
    /// The state source (the runtime, or a script in tests) failed.
    #[error("state source: {0}")]
    StateSource(String),
    /// A configuration value is out of range.
    #[error("invalid configuration: {field} = {value}: {reason}")]
    Config {
        /// The field.
        field: &'static str,
        /// Its value as written.
        value: String,
        /// What is accepted.
        reason: String,
    },
}

/// Result with the crate's [`Error`].
pub type Result<T, E = Error> = std::result::Result<T, E>;
