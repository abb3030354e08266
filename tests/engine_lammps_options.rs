//! The LAMMPS-equivalent contact options in the closed-form style of docs/physics.md §8 (cases
//! B13–B15): `rolling sds` (§2.4), the hysteretic JKR form of LAMMPS `jkr` (§3.2) and `damping
//! tsuji` (§1.2).

mod engine_support;

use demcal::dem::contact::{self, ContactHistory, Geometry, PairLaw};
use demcal::dem::{
    AdhesiveLoad, ContactLaw, DampingModel, JkrForm, Normal, ParticleInit, Rolling, TimeStepRule,
    Vec3, jkr,
};
use engine_support::*;

const R: f64 = 1e-3;

/// A pair of R = 1 mm spheres of the B1 material, overlap `delta`, i spinning at ω about y, j at
/// rest, no translation: the rolling velocity is `R*(ω × n)` with n = x.
fn rolling_pair(delta: f64, omega: f64) -> Geometry {
    let m = sphere_mass(&b1_material(), R);
    let inertia = 0.4 * m * R * R;
    Geometry {
        n: Vec3::new(1.0, 0.0, 0.0),
        delta,
        r_star: 0.5 * R,
        m_star: 0.5 * m,
        l_i: R - 0.5 * delta,
        l_j: R - 0.5 * delta,
        v_rel: Vec3::zeros(),
        omega_i: Vec3::new(0.0, omega, 0.0),
        omega_j: Vec3::zeros(),
        inertia_i: inertia,
        inertia_j: inertia,
        roll_i: inertia + m * R * R,
        roll_j: inertia + m * R * R,
    }
}

fn sds(k: f64, gamma: f64, mu: f64) -> Rolling {
    Rolling::Sds {
        stiffness_n_m: k,
        damping_n_s_m: gamma,
        coefficient: mu,
    }
}

/// B13: sds under a Hertz load. Turned at constant ω, the couple is the spring's
/// `−k_roll R*² θ − γ_roll R*² ω` while `k_roll R* θ ≤ μ_roll F_n` (the elastic range), then stays
/// at the cap `R* μ_roll F_n` (the slider); turned back, it unloads along the spring from the cap.
#[test]
fn b13_sds_elastic_range_then_slider_at_the_cap() {
    let m = b1_material();
    let (k, gamma, mu) = (500.0, 2e-3, 0.2);
    let law = ContactLaw::hertz_mindlin(1.0, 0.0).with_rolling(sds(k, gamma, mu));
    law.validate("law").unwrap();
    let pl = PairLaw::new(&m, &m, &law);
    let delta: f64 = 2e-6;
    let rs = 0.5 * R;
    let f_n = 4.0 / 3.0 * e_star(&m) * rs.sqrt() * delta.powf(1.5);
    let cap = rs * mu * f_n;
    let (omega, dt) = (0.5, 1e-6);
    let theta_cap = mu * f_n / (k * rs);
    let mut h = ContactHistory::default();
    let g = rolling_pair(delta, omega);
    let mut theta = 0.0;
    let mut saw = [false; 2];
    for _ in 0..(3.0 * theta_cap / (omega * dt)) as usize {
        let out = contact::evaluate(&pl, &g, &mut h, dt, 1.0 / dt).expect("in contact");
        theta += omega * dt;
        let c = out.couple_i;
        assert!(
            c.x.abs() < 1e-20 && c.z.abs() < 1e-20,
            "couple off the axis: {c:?}"
        );
        let elastic = -(k * theta + gamma * omega) * rs * rs;
        if elastic.abs() <= cap * (1.0 - 1e-9) {
            assert!(
                rel(c.y, elastic) < 1e-9,
                "θ {theta}: couple {} vs spring {elastic}",
                c.y
            );
            saw[0] = true;
        } else if elastic.abs() >= cap * (1.0 + 1e-9) {
            assert!(rel(c.y, -cap) < 1e-12, "θ {theta}: {} vs cap {}", c.y, -cap);
            saw[1] = true;
        }
        assert_eq!(out.torque_j, -c, "the couple on j is the opposite one");
    }
    assert!(saw[0] && saw[1], "both ranges visited");
    // Reverse: from the cap the spring unloads with its stiffness, no damping step lost.
    let back = rolling_pair(delta, -omega);
    let mut turned = 0.0;
    for _ in 0..(0.5 * theta_cap / (omega * dt)) as usize {
        let out = contact::evaluate(&pl, &back, &mut h, dt, 1.0 / dt).expect("in contact");
        turned += omega * dt;
        // The slider left ξ_r where spring + dashpot equal the cap: k ξ = μF_n − γ R* ω.
        let spring = -(cap - gamma * omega * rs * rs) + k * rs * rs * turned;
        let expected = spring + gamma * omega * rs * rs;
        assert!(
            rel(out.couple_i.y, expected) < 1e-6,
            "unloading by {turned}: {} vs {expected}",
            out.couple_i.y
        );
    }
}

/// B13b: under JKR the sds cap is LAMMPS's critical force `|F_JKR + 2F_c|`, in net tension too.
#[test]
fn b13b_sds_cap_under_jkr_is_the_thornton_load() {
    let m = b1_material();
    let gamma_s = 0.855;
    let (k, mu) = (50.0, 0.3);
    let law = ContactLaw::jkr_mindlin(1.0, 0.0, gamma_s, AdhesiveLoad::Thornton)
        .with_rolling(sds(k, 0.0, mu));
    let pl = PairLaw::new(&m, &m, &law);
    let (es, rs) = (e_star(&m), 0.5 * R);
    let fc = 3.0 * std::f64::consts::PI * gamma_s * rs;
    for delta in [2e-6, 0.0, -2e-6] {
        let mut h = ContactHistory::default();
        let g = rolling_pair(delta, 5.0);
        let mut c = 0.0;
        for _ in 0..20_000 {
            c = contact::evaluate(&pl, &g, &mut h, 1e-6, 1e6)
                .expect("in range")
                .couple_i
                .y;
        }
        let x = jkr::contact_radius_sqrt(delta, gamma_s, es, rs, 0.0);
        let f_jkr = jkr::force(x * x, gamma_s, es, rs);
        let cap = rs * mu * (f_jkr + 2.0 * fc).abs();
        assert!(rel(c, -cap) < 1e-9, "δ {delta}: couple {c} vs cap {}", -cap);
    }
}

fn hysteretic(gamma_s: f64) -> ContactLaw {
    let mut law = ContactLaw::jkr_mindlin(1.0, 0.0, gamma_s, AdhesiveLoad::Thornton);
    law.normal = Normal::Jkr {
        surface_energy_j_m2: gamma_s,
        load: AdhesiveLoad::Thornton,
        form: JkrForm::Hysteretic,
    };
    law
}

/// B14: LAMMPS's pull-off overlap is the overlap of maximum tension, `−(3π²γ²R*/(16E*²))^{1/3}`
/// `= −1.2277 (R*γ²/E*²)^{1/3}`, at `a = (9πγR*²/(4E*))^{1/3}`, where `F = −F_c`.
#[test]
fn b14_pull_off_overlap_is_lammps_s() {
    let (es, rs, g) = (e_star(&b1_material()), 0.5 * R, 0.855);
    let d = jkr::pull_off_overlap(g, es, rs);
    let a = (9.0 * std::f64::consts::PI * g * rs * rs / (4.0 * es)).cbrt();
    assert!(rel(d, jkr::overlap(a, g, es, rs)) < 1e-12, "{d}");
    assert!(
        rel(
            d,
            -1.227_722_850_784_288_8 * (rs * g * g / (es * es)).cbrt()
        ) < 1e-12
    );
    assert!(
        rel(
            jkr::force(a, g, es, rs),
            -3.0 * std::f64::consts::PI * g * rs
        ) < 1e-12
    );
    assert_eq!(d, jkr::points(g, es, rs).delta_peak_m);
    // The soil heap at γ·h = 6 J/m² (G 5 MPa, ν 0.3, R* 2 mm): −13.8 µm, against EDEM's −28.5.
    let soil_e = 2.0 * 5e6 * 1.3 / (2.0 * (1.0 - 0.09));
    assert!(rel(jkr::pull_off_overlap(6.0, soil_e, 2e-3), -13.77e-6) < 1e-3);
    assert!(rel(jkr::cutoff_overlap(6.0, soil_e, 2e-3), -28.5e-6) < 2e-3);
}

/// B14b: two kinematic spheres close slowly from a gap inside the pull-off distance, compress to
/// 1.5 δ₀ and separate. No force before touch; at touch it jumps onto `F_JKR(a(δ))` (−8/9 F_c);
/// loading and unloading follow that curve, through −F_c, and the contact breaks at the
/// pull-off overlap.
#[test]
fn b14b_hysteretic_jkr_forms_at_touch_and_breaks_at_pull_off() {
    let m = b1_material();
    let (es, rs, gs) = (e_star(&m), 0.5 * R, 0.855);
    let p = jkr::points(gs, es, rs);
    let fc = p.pull_off_force_n;
    let d_po = jkr::pull_off_overlap(gs, es, rs);
    let mut w = one_material_world(
        m,
        hysteretic(gs),
        Vec3::zeros(),
        TimeStepRule::Fraction(0.2),
    );
    let speed = 1e-5;
    let start = 0.5 * d_po;
    let a = w
        .add_particle(ParticleInit {
            kinematic: true,
            ..ParticleInit::new(0, R, Vec3::new(-R + 0.5 * start, 0.0, 0.0))
        })
        .unwrap();
    let b = w
        .add_particle(ParticleInit {
            kinematic: true,
            velocity_m_s: Vec3::new(-speed, 0.0, 0.0),
            ..ParticleInit::new(0, R, Vec3::new(R - 0.5 * start, 0.0, 0.0))
        })
        .unwrap();
    let overlap = |w: &demcal::dem::World| 2.0 * R - (w.position(b) - w.position(a)).norm();
    let on_curve = |delta: f64| {
        let x = jkr::contact_radius_sqrt(delta, gs, es, rs, 0.0);
        jkr::force(x * x, gs, es, rs)
    };
    // Approach: nothing in the gap.
    let mut f_touch = None;
    let mut worst: f64 = 0.0;
    while overlap(&w) < 1.5 * p.delta0_m {
        w.step().unwrap();
        let (d, f) = (overlap(&w), w.contact_force(b).x);
        if d <= 0.0 {
            assert_eq!(f, 0.0, "force before touch at δ {d}");
            assert_eq!(w.contact_count(), 0);
        } else {
            f_touch.get_or_insert(f);
            worst = worst.max((f - on_curve(d)).abs() / fc);
        }
        assert!(w.time_s() < 2.0, "never touched");
    }
    assert!(
        rel(f_touch.unwrap(), -8.0 / 9.0 * fc) < 5e-3,
        "F at touch {:?}",
        f_touch
    );
    // Unload and pull apart.
    w.set_velocity(b, Vec3::new(speed, 0.0, 0.0));
    let mut min_f = f64::INFINITY;
    let (mut last_in, mut first_out) = (None, None);
    while first_out.is_none() {
        w.step().unwrap();
        let (d, f) = (overlap(&w), w.contact_force(b).x);
        if w.contact_count() == 1 {
            assert!(d >= d_po, "held beyond pull-off at δ {d}");
            worst = worst.max((f - on_curve(d)).abs() / fc);
            min_f = min_f.min(f);
            last_in = Some(d);
        } else {
            assert_eq!(f, 0.0);
            first_out = Some(d);
        }
        assert!(w.time_s() < 4.0, "never broke");
    }
    assert!(worst < 5e-3, "deviation from F_JKR(a(δ)): {worst} F_c");
    assert!(rel(min_f, -fc) < 5e-3, "most tensile {min_f} vs {}", -fc);
    let step = speed * w.time_step_s().unwrap();
    assert!(
        last_in.unwrap() - d_po < 2.0 * step && first_out.unwrap() < d_po,
        "breaks at {:?}..{:?}, LAMMPS pull-off {d_po}",
        last_in,
        first_out
    );
    // Closing again from the gap: no force until touch (EDEM V1 would attract here).
    w.set_velocity(b, Vec3::new(-speed, 0.0, 0.0));
    while overlap(&w) < 0.5 * d_po {
        w.step().unwrap();
        assert_eq!(w.contact_count(), 0);
    }
}

fn tsuji(e: f64) -> ContactLaw {
    let mut law = ContactLaw::hertz_mindlin(e, 0.0);
    law.damping.model = DampingModel::Tsuji;
    law
}

/// B15: head-on impacts under `damping tsuji` rebound at the restitution e that Tsuji's α(e)
/// is fitted to (the polynomial's fit error is below 1e−3), independently of the impact speed,
/// pair and wall alike.
#[test]
fn b15_tsuji_restitution_of_a_head_on_impact() {
    for e in [0.1, 0.3, 0.5, 0.7, 0.9] {
        for (v, wall) in [(0.1, false), (2.0, false), (0.5, true)] {
            let c = collide(b1_material(), tsuji(e), v, 400.0, wall);
            assert!(
                (c.v_out_over_in - e).abs() < 3e-3,
                "e {e}, v {v}, wall {wall}: rebound {}",
                c.v_out_over_in
            );
        }
    }
    assert!((contact::tsuji_alpha(0.5) - 0.340_740_625).abs() < 1e-12);
}

/// The options are recorded: a law with them serializes its choices and reads back equal; the
/// defaults add no key (results and input hashes of existing specs are unchanged).
#[test]
fn options_are_recorded_and_defaults_add_no_key() {
    let mut law = hysteretic(1.0).with_rolling(sds(100.0, 0.1, 0.3));
    law.damping.model = DampingModel::Tsuji;
    let v = serde_json::to_value(&law).unwrap();
    assert_eq!(v["normal"]["form"], "hysteretic");
    assert_eq!(v["damping"]["model"], "tsuji");
    assert_eq!(v["rolling"]["model"], "sds");
    assert_eq!(v["rolling"]["stiffness_n_m"], 100.0);
    let back: ContactLaw = serde_json::from_value(v).unwrap();
    assert_eq!(back, law);
    let plain = serde_json::to_value(ContactLaw::jkr_mindlin(
        0.5,
        0.5,
        1.0,
        AdhesiveLoad::Thornton,
    ))
    .unwrap();
    assert!(plain["normal"].get("form").is_none() && plain["damping"].get("model").is_none());
    let bad = ContactLaw::hertz_mindlin(0.5, 0.5).with_rolling(sds(0.0, 0.0, 0.1));
    let e = bad.validate("law").unwrap_err().to_string();
    assert!(
        e.contains("law.rolling.stiffness_n_m") && e.contains("> 0"),
        "{e}"
    );
}

/// Not a check: scores LAMMPS final states with demcal's own angle extraction and heap verdict
/// (defaults of `[angle]` and `[heap]`, grains above the plate, no funnel), one `SCORE {json}`
/// line per dump. The dumps (`write_dump … custom … id x y z radius`) are named, comma-separated,
/// in `DEMCAL_LAMMPS_DUMPS`; `scripts/reference/lammps_repose.py` runs this (docs/repose.md,
/// "LAMMPS reference check").
#[test]
#[ignore = "reads the LAMMPS dumps in DEMCAL_LAMMPS_DUMPS; run by scripts/reference/lammps_repose.py"]
fn score_lammps_dumps() {
    use demcal::lab::angle::{AngleSettings, extract};
    use demcal::lab::heap::{HeapCriteria, HeapVerdict};
    let list = std::env::var("DEMCAL_LAMMPS_DUMPS").unwrap_or_default();
    for path in list.split(',').filter(|p| !p.is_empty()) {
        let text = std::fs::read_to_string(path).unwrap_or_else(|e| panic!("{path}: {e}"));
        let mut lines = text.lines();
        let header = lines
            .by_ref()
            .find(|l| l.starts_with("ITEM: ATOMS"))
            .unwrap_or_else(|| panic!("{path}: no ITEM: ATOMS"));
        let cols: Vec<&str> = header.split_whitespace().skip(2).collect();
        let col = |name: &str| {
            cols.iter()
                .position(|c| *c == name)
                .unwrap_or_else(|| panic!("{path}: no column {name}"))
        };
        let (ix, iy, iz, ir) = (col("x"), col("y"), col("z"), col("radius"));
        let (mut pos, mut rad) = (Vec::new(), Vec::new());
        for l in lines {
            let v: Vec<f64> = l
                .split_whitespace()
                .map(|x| x.parse().unwrap_or(f64::NAN))
                .collect();
            if v.len() == cols.len() && v[iz] > -v[ir] {
                pos.push([v[ix], v[iy], v[iz]]);
                rad.push(v[ir]);
            }
        }
        let score = match extract(&pos, &rad, 0.0, None, &AngleSettings::default()) {
            Ok(fit) => {
                let verdict = HeapVerdict::judge(&fit, None, &HeapCriteria::default());
                serde_json::json!({
                    "file": path,
                    "particles": pos.len(),
                    "angle_deg": fit.angle_deg,
                    "angles_deg": fit.angles_deg,
                    "angle_sd_deg": fit.angle_sd_deg,
                    "geometric_angle_deg": fit.geometric_angle_deg,
                    "heap_height_m": fit.heap_height_m,
                    "formed": verdict.formed,
                    "heap": verdict,
                })
            }
            Err(e) => serde_json::json!({"file": path, "error": e.to_string()}),
        };
        println!("SCORE {score}");
    }
}

/// The soil sheet selects the options and hands them to the engine's sheet and law: the choice a
/// result's `settings` records is the one that runs.
#[test]
fn soil_sheet_selects_the_options() {
    use demcal::dem::{Interaction, RollingModel};
    use demcal::lab::scaling::ParticleScaling;
    use demcal::lab::soil::SoilSpec;
    let spec: SoilSpec = serde_json::from_value(serde_json::json!({
        "jkr_form": "hysteretic", "damping_model": "tsuji", "rolling_model": "sds",
        "rolling_stiffness_n_m": 1000.0, "rolling_damping_n_s_m": 0.5, "tangential_rescale": true
    }))
    .unwrap();
    let layer = spec.resolve(None, None, "soil").unwrap();
    let law = layer
        .interaction(&ParticleScaling::new(2.0, "h").unwrap())
        .law("soil")
        .unwrap();
    assert!(matches!(
        law.normal,
        Normal::Jkr {
            form: JkrForm::Hysteretic,
            ..
        }
    ));
    assert_eq!(law.damping.model, DampingModel::Tsuji);
    assert_eq!(law.rolling, sds(1000.0, 0.5, layer.rolling_friction));
    let v = serde_json::to_value(&layer).unwrap();
    assert_eq!(v["jkr_form"], "hysteretic");
    assert_eq!(v["rolling_stiffness_n_m"], 1000.0);
    let plain =
        serde_json::to_value(SoilSpec::default().resolve(None, None, "soil").unwrap()).unwrap();
    for key in [
        "jkr_form",
        "damping_model",
        "rolling_stiffness_n_m",
        "tangential_rescale",
    ] {
        assert!(plain.get(key).is_none(), "default soil serializes {key}");
    }
    let e = Interaction {
        rolling_model: RollingModel::Sds,
        ..Default::default()
    }
    .law("it")
    .unwrap_err()
    .to_string();
    assert!(e.contains("it.rolling_stiffness_n_m"), "{e}");
    let e = SoilSpec {
        rolling_model: Some(RollingModel::Sds),
        ..Default::default()
    }
    .resolve(None, None, "soil")
    .unwrap_err()
    .to_string();
    assert!(e.contains("soil.rolling_stiffness_n_m"), "{e}");
}
