//! Errors of the design-of-experiments layer. Each names the offending field, factor or term.

use thiserror::Error;

#[derive(Debug, Error, Clone, PartialEq)]
pub enum DoeError {
    /// A parameter outside its allowed range (`field` is a dotted path such as `design.factors`).
    #[error("{field}: {message}")]
    Invalid { field: String, message: String },
    /// A named column is not in the table.
    #[error("{field}: column `{name}` not found (columns: {available})")]
    MissingColumn {
        field: String,
        name: String,
        available: String,
    },
    /// A cell is not a finite number.
    #[error("row {row}, column `{column}`: `{value}` is not a finite number")]
    BadNumber {
        row: usize,
        column: String,
        value: String,
    },
    /// The model matrix is rank-deficient: these terms are linear combinations of earlier ones.
    #[error("the design cannot estimate the model: {} aliased with earlier terms ({n} runs, {p} terms)", .aliased.join(", "))]
    Aliased {
        aliased: Vec<String>,
        n: usize,
        p: usize,
    },
    /// Too few runs to leave residual degrees of freedom.
    #[error("{n} runs cannot fit {p} terms with residual degrees of freedom left (need at least {})", .p + 1)]
    TooFewRuns { n: usize, p: usize },
    /// Reading the CSV failed.
    #[error("reading {path}: {message}")]
    Io { path: String, message: String },
}

/// Shorthand for [`DoeError::Invalid`].
pub(crate) fn invalid(field: impl Into<String>, message: impl Into<String>) -> DoeError {
    DoeError::Invalid {
        field: field.into(),
        message: message.into(),
    }
}
