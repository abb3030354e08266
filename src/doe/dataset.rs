//! A table of runs: factor settings (actual units) and one or more measured responses, read from
//! CSV or built in code.
//!
//! Invariants: every run has one finite value per factor and per response; each factor has at
//! least two distinct levels (its coding comes from the smallest and largest, unless given).

use std::path::Path;

use serde::{Deserialize, Serialize};

use super::coding::{Factor, code_point};
use super::error::{DoeError, invalid};

/// One response column.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Response {
    pub name: String,
    pub values: Vec<f64>,
}

/// Runs of an experiment, ready to fit.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Dataset {
    pub factors: Vec<Factor>,
    /// `runs[r][i]`: actual value of factor `i` in run `r`.
    pub runs: Vec<Vec<f64>>,
    pub responses: Vec<Response>,
}

impl Dataset {
    /// Build and validate a dataset; factor codings are taken as given.
    pub fn new(
        factors: Vec<Factor>,
        runs: Vec<Vec<f64>>,
        responses: Vec<Response>,
    ) -> Result<Dataset, DoeError> {
        if factors.is_empty() {
            return Err(invalid("factors", "at least one factor is needed"));
        }
        for (r, run) in runs.iter().enumerate() {
            if run.len() != factors.len() {
                return Err(invalid(
                    format!("runs[{r}]"),
                    format!(
                        "has {} values, expected one per factor ({})",
                        run.len(),
                        factors.len()
                    ),
                ));
            }
            if let Some((i, v)) = run.iter().enumerate().find(|(_, v)| !v.is_finite()) {
                return Err(invalid(
                    format!("runs[{r}].{}", factors[i].name),
                    format!("{v} is not finite"),
                ));
            }
        }
        for resp in &responses {
            if resp.values.len() != runs.len() {
                return Err(invalid(
                    format!("responses.{}", resp.name),
                    format!("has {} values for {} runs", resp.values.len(), runs.len()),
                ));
            }
            if let Some((r, v)) = resp.values.iter().enumerate().find(|(_, v)| !v.is_finite()) {
                return Err(invalid(
                    format!("responses.{}[{r}]", resp.name),
                    format!("{v} is not finite"),
                ));
            }
        }
        Ok(Dataset {
            factors,
            runs,
            responses,
        })
    }

    /// Build a dataset whose factor codings come from each factor's smallest and largest level.
    pub fn from_columns(
        factor_names: &[&str],
        runs: Vec<Vec<f64>>,
        responses: Vec<Response>,
    ) -> Result<Dataset, DoeError> {
        let mut factors = Vec::with_capacity(factor_names.len());
        for (i, name) in factor_names.iter().enumerate() {
            let levels: Vec<f64> = runs.iter().filter_map(|r| r.get(i).copied()).collect();
            factors.push(Factor::from_levels(name, &levels)?);
        }
        Dataset::new(factors, runs, responses)
    }

    /// Read a CSV with a header row; `factors` and `responses` name its columns.
    pub fn from_csv_path(
        path: &Path,
        factors: &[&str],
        responses: &[&str],
    ) -> Result<Dataset, DoeError> {
        let text = std::fs::read_to_string(path).map_err(|e| DoeError::Io {
            path: path.display().to_string(),
            message: e.to_string(),
        })?;
        Dataset::from_csv_str(&text, factors, responses).map_err(|e| match e {
            DoeError::Io { message, .. } => DoeError::Io {
                path: path.display().to_string(),
                message,
            },
            other => other,
        })
    }

    /// Parse CSV text (see [`Dataset::from_csv_path`]).
    pub fn from_csv_str(
        text: &str,
        factors: &[&str],
        responses: &[&str],
    ) -> Result<Dataset, DoeError> {
        let mut reader = csv::ReaderBuilder::new()
            .trim(csv::Trim::All)
            .from_reader(text.as_bytes());
        let io = |e: csv::Error| DoeError::Io {
            path: "<csv>".into(),
            message: e.to_string(),
        };
        let header: Vec<String> = reader
            .headers()
            .map_err(io)?
            .iter()
            .map(str::to_string)
            .collect();
        let column = |field: &str, name: &str| {
            header
                .iter()
                .position(|h| h == name)
                .ok_or_else(|| DoeError::MissingColumn {
                    field: field.to_string(),
                    name: name.to_string(),
                    available: header.join(", "),
                })
        };
        let fcols = factors
            .iter()
            .map(|f| column("--factors", f))
            .collect::<Result<Vec<_>, _>>()?;
        let rcols = responses
            .iter()
            .map(|r| column("--responses", r))
            .collect::<Result<Vec<_>, _>>()?;
        let mut runs = Vec::new();
        let mut values = vec![Vec::new(); responses.len()];
        for (row, rec) in reader.records().enumerate() {
            let rec = rec.map_err(io)?;
            let num = |c: usize| -> Result<f64, DoeError> {
                let s = rec.get(c).unwrap_or("");
                s.parse::<f64>()
                    .ok()
                    .filter(|v| v.is_finite())
                    .ok_or_else(|| DoeError::BadNumber {
                        row: row + 1,
                        column: header[c].clone(),
                        value: s.to_string(),
                    })
            };
            runs.push(
                fcols
                    .iter()
                    .map(|&c| num(c))
                    .collect::<Result<Vec<_>, _>>()?,
            );
            for (k, &c) in rcols.iter().enumerate() {
                values[k].push(num(c)?);
            }
        }
        let responses = responses
            .iter()
            .zip(values)
            .map(|(n, values)| Response {
                name: n.to_string(),
                values,
            })
            .collect();
        Dataset::from_columns(factors, runs, responses)
    }

    /// Runs in coded units.
    pub fn coded_runs(&self) -> Vec<Vec<f64>> {
        self.runs
            .iter()
            .map(|r| code_point(&self.factors, r))
            .collect()
    }

    /// The values of a response, by name.
    pub fn response(&self, name: &str) -> Result<&[f64], DoeError> {
        self.responses
            .iter()
            .find(|r| r.name == name)
            .map(|r| r.values.as_slice())
            .ok_or_else(|| DoeError::MissingColumn {
                field: "response".into(),
                name: name.into(),
                available: self
                    .responses
                    .iter()
                    .map(|r| r.name.as_str())
                    .collect::<Vec<_>>()
                    .join(", "),
            })
    }
}
