//! Experimental designs in coded units: steepest-ascent paths, Box–Behnken (3–7 factors),
//! central composite (face-centred and rotatable), full factorial; seeded randomised run order.
//!
//! Invariants: a [`Design`] holds one coded point per run in standard order plus a run order (a
//! permutation of the run indices); actual settings always come from the factors' codings, so
//! `coded → actual → coded` is exact up to rounding.

use rand::SeedableRng;
use rand::seq::SliceRandom;
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

use super::coding::{Factor, actual_point};
use super::error::{DoeError, invalid};

/// Which generator made a design.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case", tag = "type")]
pub enum DesignKind {
    BoxBehnken { centre_points: usize },
    CentralComposite { alpha: f64, centre_points: usize },
    FullFactorial { levels: Vec<usize> },
}

/// A design: runs in coded units and the order in which to run them.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Design {
    pub kind: DesignKind,
    pub factors: Vec<Factor>,
    /// Coded settings in standard order.
    pub coded: Vec<Vec<f64>>,
    /// `run_order[i]` = index into `coded` of the i-th run to perform.
    pub run_order: Vec<usize>,
}

impl Design {
    fn new(kind: DesignKind, k: usize, coded: Vec<Vec<f64>>) -> Design {
        let factors = (1..=k).map(|i| Factor::unit(&format!("X{i}"))).collect();
        let run_order = (0..coded.len()).collect();
        Design {
            kind,
            factors,
            coded,
            run_order,
        }
    }

    /// Attach real factors (names and codings); their number must match the design.
    pub fn with_factors(mut self, factors: Vec<Factor>) -> Result<Design, DoeError> {
        if factors.len() != self.factors.len() {
            return Err(invalid(
                "design.factors",
                format!(
                    "{} factors given for a {}-factor design",
                    factors.len(),
                    self.factors.len()
                ),
            ));
        }
        self.factors = factors;
        Ok(self)
    }

    /// Shuffle the run order with a seeded ChaCha8 generator (same seed ⇒ same order).
    pub fn randomized(mut self, seed: u64) -> Design {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        self.run_order = (0..self.coded.len()).collect();
        self.run_order.shuffle(&mut rng);
        self
    }

    /// Actual settings of every run in standard order.
    pub fn actual(&self) -> Vec<Vec<f64>> {
        self.coded
            .iter()
            .map(|c| actual_point(&self.factors, c))
            .collect()
    }

    /// Actual settings in run order, each with its standard-order index.
    pub fn runs_in_order(&self) -> Vec<(usize, Vec<f64>)> {
        self.run_order
            .iter()
            .map(|&i| (i, actual_point(&self.factors, &self.coded[i])))
            .collect()
    }

    /// Number of runs at the design centre.
    pub fn centre_runs(&self) -> usize {
        self.coded
            .iter()
            .filter(|c| c.iter().all(|v| v.abs() < 1e-12))
            .count()
    }
}

/// Factor blocks of the Box–Behnken (1960) designs: each block's factors take all ±1
/// combinations while the others stay at 0. k = 3, 4, 5 pair every two factors; k = 6 and 7 use
/// the published three-factor blocks (48 and 56 edge runs).
fn bbd_blocks(k: usize) -> Vec<Vec<usize>> {
    match k {
        6 => vec![
            vec![0, 1, 3],
            vec![1, 2, 4],
            vec![2, 3, 5],
            vec![0, 3, 4],
            vec![1, 4, 5],
            vec![0, 2, 5],
        ],
        7 => vec![
            vec![3, 4, 5],
            vec![0, 5, 6],
            vec![1, 4, 6],
            vec![0, 1, 3],
            vec![2, 3, 6],
            vec![0, 2, 4],
            vec![1, 2, 5],
        ],
        _ => {
            let mut b = Vec::new();
            for i in 0..k {
                for j in i + 1..k {
                    b.push(vec![i, j]);
                }
            }
            b
        }
    }
}

/// Box–Behnken design for `k` = 3…7 factors with `centre_points` centre runs appended.
pub fn box_behnken(k: usize, centre_points: usize) -> Result<Design, DoeError> {
    if !(3..=7).contains(&k) {
        return Err(invalid(
            "design.factors",
            format!("Box–Behnken needs 3 to 7 factors, got {k}"),
        ));
    }
    let mut coded = Vec::new();
    for block in bbd_blocks(k) {
        for signs in 0..(1usize << block.len()) {
            let mut p = vec![0.0; k];
            // Standard order: the last factor of the block varies fastest, low level first.
            for (b, &f) in block.iter().enumerate() {
                let bit = (signs >> (block.len() - 1 - b)) & 1;
                p[f] = if bit == 1 { 1.0 } else { -1.0 };
            }
            coded.push(p);
        }
    }
    coded.extend(std::iter::repeat_n(vec![0.0; k], centre_points));
    Ok(Design::new(
        DesignKind::BoxBehnken { centre_points },
        k,
        coded,
    ))
}

/// Axial distance of a central composite design.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Alpha {
    /// α = 1: axial points on the faces of the cube (three levels per factor).
    FaceCentred,
    /// α = (2ᵏ)^{1/4}: prediction variance depends only on the distance from the centre.
    Rotatable,
}

/// Central composite design: 2ᵏ factorial corners, 2k axial points at ±α, `centre_points` centres.
pub fn central_composite(k: usize, alpha: Alpha, centre_points: usize) -> Result<Design, DoeError> {
    if !(2..=8).contains(&k) {
        return Err(invalid(
            "design.factors",
            format!("central composite supports 2 to 8 factors, got {k}"),
        ));
    }
    let a = match alpha {
        Alpha::FaceCentred => 1.0,
        Alpha::Rotatable => ((1usize << k) as f64).powf(0.25),
    };
    let mut coded = full_factorial_points(&vec![2; k]);
    for i in 0..k {
        for s in [-a, a] {
            let mut p = vec![0.0; k];
            p[i] = s;
            coded.push(p);
        }
    }
    coded.extend(std::iter::repeat_n(vec![0.0; k], centre_points));
    Ok(Design::new(
        DesignKind::CentralComposite {
            alpha: a,
            centre_points,
        },
        k,
        coded,
    ))
}

/// Full factorial with `levels[i]` equally spaced coded levels in [−1, 1] for factor i (≥ 2 each).
pub fn full_factorial(levels: &[usize]) -> Result<Design, DoeError> {
    if levels.is_empty() {
        return Err(invalid("design.levels", "at least one factor is needed"));
    }
    if let Some(i) = levels.iter().position(|&l| l < 2) {
        return Err(invalid(
            format!("design.levels[{i}]"),
            format!("needs at least 2 levels, got {}", levels[i]),
        ));
    }
    let total: usize = levels.iter().product();
    if total > 100_000 {
        return Err(invalid(
            "design.levels",
            format!("{total} runs exceed the limit of 100000"),
        ));
    }
    Ok(Design::new(
        DesignKind::FullFactorial {
            levels: levels.to_vec(),
        },
        levels.len(),
        full_factorial_points(levels),
    ))
}

fn full_factorial_points(levels: &[usize]) -> Vec<Vec<f64>> {
    let total: usize = levels.iter().product();
    (0..total)
        .map(|mut idx| {
            // Standard (Yates) order: the first factor varies fastest.
            levels
                .iter()
                .map(|&l| {
                    let v = idx % l;
                    idx /= l;
                    -1.0 + 2.0 * v as f64 / (l - 1) as f64
                })
                .collect()
        })
        .collect()
}

/// A steepest-ascent (or descent) path in actual units: `points` settings `start + i·step`.
pub fn steepest_path(
    start: &[f64],
    step: &[f64],
    points: usize,
) -> Result<Vec<Vec<f64>>, DoeError> {
    if start.len() != step.len() || start.is_empty() {
        return Err(invalid(
            "path.step",
            format!(
                "needs one step per factor: {} start values, {} steps",
                start.len(),
                step.len()
            ),
        ));
    }
    if points < 2 {
        return Err(invalid(
            "path.points",
            format!("needs at least 2 points, got {points}"),
        ));
    }
    if let Some(i) = start.iter().chain(step).position(|v| !v.is_finite()) {
        return Err(invalid("path", format!("value {i} is not finite")));
    }
    if step.iter().all(|s| *s == 0.0) {
        return Err(invalid("path.step", "all steps are zero"));
    }
    Ok((0..points)
        .map(|i| {
            start
                .iter()
                .zip(step)
                .map(|(s, d)| s + i as f64 * d)
                .collect()
        })
        .collect())
}

/// Index of the path run whose response is closest to `target` (the paper's Table 2 step choice;
/// ties go to the earlier run).
pub fn closest_to_target(responses: &[f64], target: f64) -> Result<usize, DoeError> {
    responses
        .iter()
        .enumerate()
        .filter(|(_, y)| y.is_finite())
        .min_by(|a, b| (a.1 - target).abs().total_cmp(&(b.1 - target).abs()))
        .map(|(i, _)| i)
        .ok_or_else(|| invalid("path.responses", "no finite response"))
}

/// Factors for a response-surface design around path run `best`: its neighbours on the path
/// become the low and high levels (the paper: Table 2 runs 2 and 4 around run 3).
pub fn factors_around_path_point(
    names: &[&str],
    path: &[Vec<f64>],
    best: usize,
) -> Result<Vec<Factor>, DoeError> {
    if best == 0 || best + 1 >= path.len() {
        return Err(invalid(
            "path.best",
            format!(
                "run {best} needs a neighbour on each side (path has {} runs)",
                path.len()
            ),
        ));
    }
    if names.len() != path[best].len() {
        return Err(invalid(
            "path.factors",
            format!("{} names for {} factors", names.len(), path[best].len()),
        ));
    }
    names
        .iter()
        .enumerate()
        .map(|(i, n)| {
            let (a, b) = (path[best - 1][i], path[best + 1][i]);
            Factor::new(n, a.min(b), a.max(b))
        })
        .collect()
}
