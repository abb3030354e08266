//! The centre-point diagnostic where the design *can* separate a centre offset from curvature
//! (face-centred CCD: axial runs), on synthetic surfaces with known truth.

use demcal::doe::design::{self, Alpha};
use demcal::doe::terms::quadratic_terms;
use demcal::doe::{self, fit::fit_coded};

/// Replicate-like scatter, deterministic: ±0.2 pattern over the run index.
fn scatter(i: usize) -> f64 {
    0.2 * (((i * 7) % 5) as f64 - 2.0) / 2.0
}

fn surface(x: &[f64]) -> f64 {
    30.0 + 1.5 * x[0] - 0.8 * x[1] + 0.4 * x[0] * x[2]
        - 3.0 * x[0] * x[0]
        - 2.0 * x[1] * x[1]
        - 1.0 * x[2] * x[2]
}

#[test]
fn ccd_separates_curvature_from_a_centre_offset() {
    let d = design::central_composite(3, Alpha::FaceCentred, 6).expect("ccd");
    let honest: Vec<f64> = d
        .coded
        .iter()
        .enumerate()
        .map(|(i, x)| surface(x) + scatter(i))
        .collect();
    let fit = fit_coded(
        "y",
        d.factors.clone(),
        d.coded.clone(),
        honest,
        &quadratic_terms(3),
    )
    .expect("fit");
    let diag = doe::centre_diagnostic(&fit).expect("diagnostic");
    assert!(!diag.offset_confounded_with_curvature);
    let t = diag.offset_beyond_curvature.as_ref().expect("offset test");
    assert!(
        t.p > 0.05,
        "genuine curvature flagged as offset: p = {}",
        t.p
    );
    assert!(diag.verdict.contains("the step is curvature"));

    // Shift only the centre runs by +3: the offset test must catch it.
    let shifted: Vec<f64> = d
        .coded
        .iter()
        .enumerate()
        .map(|(i, x)| {
            surface(x)
                + scatter(i)
                + if x.iter().all(|v| *v == 0.0) {
                    3.0
                } else {
                    0.0
                }
        })
        .collect();
    let fit = fit_coded(
        "y",
        d.factors.clone(),
        d.coded.clone(),
        shifted,
        &quadratic_terms(3),
    )
    .expect("fit");
    let diag = doe::centre_diagnostic(&fit).expect("diagnostic");
    let t = diag.offset_beyond_curvature.as_ref().expect("offset test");
    assert!(t.p < 0.001, "offset of 3 not detected: p = {}", t.p);
    assert!(diag.verdict.contains("centre runs are off the surface"));
}

#[test]
fn box_behnken_cannot_tell_a_pure_offset_from_curvature() {
    // A flat surface with the centre runs lifted by 5 — the quadratic fits it perfectly with
    // squared terms, and the diagnostic says the two are confounded.
    let d = design::box_behnken(3, 5).expect("bbd");
    let y: Vec<f64> = d
        .coded
        .iter()
        .enumerate()
        .map(|(i, x)| {
            10.0 + x[0]
                + scatter(i)
                + if x.iter().all(|v| *v == 0.0) {
                    5.0
                } else {
                    0.0
                }
        })
        .collect();
    let fit = fit_coded(
        "y",
        d.factors.clone(),
        d.coded.clone(),
        y,
        &quadratic_terms(3),
    )
    .expect("fit");
    // The quadratic "finds" strong, significant curvature that is really a centre offset.
    let a = fit.anova();
    assert!(a.anova_terms.get("X1^2").expect("X1^2").p.expect("p") < 0.01);
    let diag = doe::centre_diagnostic(&fit).expect("diagnostic");
    assert!(diag.offset_confounded_with_curvature);
    assert!(diag.curvature_share_explained_by_offset.expect("share") > 0.95);
    assert!(diag.curvature_beyond_offset.as_ref().expect("test").p > 0.05);
    assert!(diag.step_p.expect("p") < 0.001);
    assert!(
        doe::centre_diagnostic(
            &fit_coded(
                "y",
                d.factors.clone(),
                d.coded[..13].to_vec(),
                vec![1.0; 13],
                &doe::terms::linear_terms(3)
            )
            .expect("fit")
        )
        .is_err()
    );
}
