//! Model terms of a polynomial response surface in coded factors and their names as
//! Design-Expert and `reference_fits.json` write them: `intercept`, `X1…Xk`, `XiXj` (i < j),
//! `Xi^2`, factors numbered from 1 in the order given.
//!
//! Invariant: a term's factor indices are 0-based internally and `i < j` for interactions.

use std::fmt;

use serde::{Deserialize, Serialize};

/// One column of the model matrix.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
#[serde(try_from = "String", into = "String")]
pub enum Term {
    Intercept,
    Linear(usize),
    Interaction(usize, usize),
    Square(usize),
}

impl Term {
    /// Value of the term at a coded point.
    pub fn eval(&self, x: &[f64]) -> f64 {
        match *self {
            Term::Intercept => 1.0,
            Term::Linear(i) => x[i],
            Term::Interaction(i, j) => x[i] * x[j],
            Term::Square(i) => x[i] * x[i],
        }
    }
    /// Exponent of each of `k` factors in the monomial.
    pub fn exponents(&self, k: usize) -> Vec<u8> {
        let mut e = vec![0u8; k];
        match *self {
            Term::Intercept => {}
            Term::Linear(i) => e[i] = 1,
            Term::Interaction(i, j) => {
                e[i] = 1;
                e[j] = 1;
            }
            Term::Square(i) => e[i] = 2,
        }
        e
    }
    /// The term whose monomial has these exponents (total degree ≤ 2).
    pub fn from_exponents(e: &[u8]) -> Option<Term> {
        let nz: Vec<(usize, u8)> = e
            .iter()
            .copied()
            .enumerate()
            .filter(|(_, v)| *v > 0)
            .collect();
        match nz.as_slice() {
            [] => Some(Term::Intercept),
            [(i, 1)] => Some(Term::Linear(*i)),
            [(i, 2)] => Some(Term::Square(*i)),
            [(i, 1), (j, 1)] => Some(Term::Interaction(*i, *j)),
            _ => None,
        }
    }
    /// Factors the term involves.
    pub fn factors(&self) -> Vec<usize> {
        match *self {
            Term::Intercept => vec![],
            Term::Linear(i) | Term::Square(i) => vec![i],
            Term::Interaction(i, j) => vec![i, j],
        }
    }
    /// Whether `self` must stay in a hierarchical model while `other` is in it (`X1` under
    /// `X1X2` and `X1^2`; the intercept under everything).
    pub fn is_parent_of(&self, other: &Term) -> bool {
        match (*self, *other) {
            (Term::Intercept, Term::Intercept) => false,
            (Term::Intercept, _) => true,
            (Term::Linear(i), Term::Interaction(a, b)) => i == a || i == b,
            (Term::Linear(i), Term::Square(a)) => i == a,
            _ => false,
        }
    }
    /// Polynomial degree.
    pub fn degree(&self) -> usize {
        match self {
            Term::Intercept => 0,
            Term::Linear(_) => 1,
            _ => 2,
        }
    }
}

impl fmt::Display for Term {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match *self {
            Term::Intercept => write!(f, "intercept"),
            Term::Linear(i) => write!(f, "X{}", i + 1),
            Term::Interaction(i, j) => write!(f, "X{}X{}", i + 1, j + 1),
            Term::Square(i) => write!(f, "X{}^2", i + 1),
        }
    }
}

impl From<Term> for String {
    fn from(t: Term) -> String {
        t.to_string()
    }
}

impl TryFrom<String> for Term {
    type Error = String;
    fn try_from(s: String) -> Result<Term, String> {
        s.parse()
    }
}

impl std::str::FromStr for Term {
    type Err = String;
    /// Parse `intercept`, `X3`, `X1X2`, `X2^2` (factor numbers from 1).
    fn from_str(s: &str) -> Result<Term, String> {
        let bad = || format!("`{s}` is not a term (intercept, Xi, XiXj with i < j, Xi^2)");
        if s == "intercept" {
            return Ok(Term::Intercept);
        }
        let idx = |t: &str| t.parse::<usize>().ok().filter(|v| *v >= 1).map(|v| v - 1);
        if let Some(body) = s.strip_prefix('X') {
            if let Some(b) = body.strip_suffix("^2") {
                return idx(b).map(Term::Square).ok_or_else(bad);
            }
            let parts: Vec<&str> = body.split('X').collect();
            return match parts.as_slice() {
                [a] => idx(a).map(Term::Linear).ok_or_else(bad),
                [a, b] => match (idx(a), idx(b)) {
                    (Some(i), Some(j)) if i < j => Ok(Term::Interaction(i, j)),
                    _ => Err(bad()),
                },
                _ => Err(bad()),
            };
        }
        Err(bad())
    }
}

/// `intercept, X1…Xk` — the first-order model.
pub fn linear_terms(k: usize) -> Vec<Term> {
    std::iter::once(Term::Intercept)
        .chain((0..k).map(Term::Linear))
        .collect()
}

/// First-order model plus all two-factor interactions.
pub fn interaction_terms(k: usize) -> Vec<Term> {
    let mut t = linear_terms(k);
    for i in 0..k {
        for j in i + 1..k {
            t.push(Term::Interaction(i, j));
        }
    }
    t
}

/// Full quadratic in Design-Expert order: intercept, linear, interactions, squares.
pub fn quadratic_terms(k: usize) -> Vec<Term> {
    let mut t = interaction_terms(k);
    t.extend((0..k).map(Term::Square));
    t
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_round_trip() {
        for t in quadratic_terms(4) {
            assert_eq!(t.to_string().parse::<Term>(), Ok(t));
        }
        assert_eq!(quadratic_terms(3).len(), 10);
        assert!("X2X1".parse::<Term>().is_err());
        assert!("X0".parse::<Term>().is_err());
    }

    #[test]
    fn hierarchy() {
        assert!(Term::Linear(0).is_parent_of(&Term::Interaction(0, 2)));
        assert!(Term::Linear(1).is_parent_of(&Term::Square(1)));
        assert!(!Term::Linear(1).is_parent_of(&Term::Square(0)));
        assert!(!Term::Square(1).is_parent_of(&Term::Linear(1)));
    }
}
