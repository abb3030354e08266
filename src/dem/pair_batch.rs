//! Two particle pairs of one Hertz–Mindlin law evaluated at once, one per SIMD lane
//! (`simd`): geometry (§0), Hertz normal force and restitution damping (§1.2), Mindlin
//! tangential spring with Coulomb cap (§1.3), CDT rolling resistance (§2.1).
//!
//! Why: the serial pair loop is bound by its roots and divisions (docs/perf/engine.md);
//! in two lanes each costs about what one scalar one did. Invariant: each lane performs the
//! operations of the scalar path (`forces::compute`'s pair kernel → [`contact::evaluate`]) in the
//! same order, with branches turned into lane selects, so its results and the history it leaves
//! are bit-identical to the scalar path's; `tests` below check this against
//! [`contact::evaluate`]. The dashpot's constant is the law's (EDEM β(e) or Tsuji, both the same
//! arithmetic). Laws this file does not cover (JKR, EPSD, sds, rescaled spring, bonds) go through
//! the scalar path ([`batchable`]).
//!
//! [`contact::evaluate`]: super::contact::evaluate

use super::Vec3;
use super::combine;
use super::contact::{ContactHistory, PairLaw};
use super::material::{CdtForm, FrictionCap, RollingModel};
use super::simd::{F2, M2, V2};

/// The per-slot particle arrays the pair kernel reads.
pub(super) struct Bodies<'a> {
    pub pos: &'a [Vec3],
    pub vel: &'a [Vec3],
    pub omega: &'a [Vec3],
    pub radius: &'a [f64],
    pub mass: &'a [f64],
    pub inertia: &'a [f64],
    pub roll: &'a [f64],
}

/// One lane's result: force on i (j gets −force) and the torques on i and j.
pub(super) type LaneOut = (Vec3, Vec3, Vec3);

/// Whether [`eval2`] covers this law: Hertz (no JKR), no spring rescale, rolling none or CDT.
pub(super) fn batchable(law: &PairLaw) -> bool {
    law.gamma == 0.0
        && !law.rescale
        && law.bond.is_none()
        && matches!(law.rolling, RollingModel::None | RollingModel::Cdt)
}

/// Evaluate the in-range pairs `ij[0]`, `ij[1]` (slots; both of `law`, which is [`batchable`],
/// neither bonded) and advance their histories, exactly as the scalar pair kernel would. `None`:
/// the lane is out of contact (δ ≤ 0) and its history has been ended.
#[inline(always)]
pub(super) fn eval2(
    law: &PairLaw,
    b: &Bodies<'_>,
    ij: [(usize, usize); 2],
    h: [&mut ContactHistory; 2],
    dt: f64,
    inv_dt: f64,
) -> [Option<LaneOut>; 2] {
    let [(i0, j0), (i1, j1)] = ij;
    let pair = |a: &[f64]| (F2::new(a[i0], a[i1]), F2::new(a[j0], a[j1]));
    let pair3 = |a: &[Vec3]| (V2::new(&a[i0], &a[i1]), V2::new(&a[j0], &a[j1]));

    // Geometry (forces.rs pair kernel).
    let (pi, pj) = pair3(b.pos);
    let d = pi - pj;
    let dist2 = d.norm_squared();
    let (ri, rj) = pair(b.radius);
    let rsum = ri + rj;
    let dist = dist2.sqrt();
    let n = d.scale(F2::splat(1.0) / dist);
    let delta = rsum - dist;
    let (mi, mj) = pair(b.mass);
    let r_star = combine::effective(ri, rj);
    let m_star = combine::effective(mi, mj);
    let half = F2::splat(0.5);
    let l_i = ri - half * delta;
    let l_j = rj - half * delta;
    let (vi, vj) = pair3(b.vel);
    let v_rel = vi - vj;
    let (omega_i, omega_j) = pair3(b.omega);

    // contact::evaluate, Hertz branch: live unless δ ≤ 0 (a NaN δ is live there too).
    let zero = F2::splat(0.0);
    let live = delta.nle(zero);
    let sqrt_rd = (r_star * delta).sqrt();
    let two_e = F2::splat(2.0 * law.e_star);
    let s_n = two_e * sqrt_rd;
    let f_e = F2::splat(2.0 / 3.0) * s_n * delta;

    let v_c = v_rel - (omega_i.scale(l_i) + omega_j.scale(l_j)).cross(n);
    let v_n = v_c.dot(n);
    let v_t = v_c - n.scale(v_n);

    let gamma_n = F2::splat(law.damping) * (s_n * m_star).sqrt();
    let mut f_n = f_e - gamma_n * v_n;
    if law.limit_force {
        f_n = f_n.max(f_e.min(zero));
    }

    let s_t = F2::splat(8.0 * law.g_star) * sqrt_rd;
    let old = V2::new(&h[0].xi, &h[1].xi);
    let mut xi = old - n.scale(old.dot(n));
    xi = xi + v_t.scale(F2::splat(dt));
    let f_te = xi.scale(-s_t);
    let cap_normal = match law.friction_cap {
        FrictionCap::PositiveNormal => f_n.max(zero),
        FrictionCap::AbsNormal => f_n.abs(),
    };
    let f_lim = F2::splat(law.mu_s) * cap_normal;
    let f_te2 = f_te.norm_squared();
    let slip = f_te2.gt(f_lim * f_lim);
    let f_stick = f_te - v_t.scale(gamma_n * F2::splat(law.sqrt_t_over_n));
    let f_t = if slip.any() {
        let f_slip = f_te.scale(f_lim / f_te2.sqrt());
        xi = V2::select(slip, (-f_slip).div(s_t), xi);
        V2::select(slip, f_slip, f_stick)
    } else {
        f_stick
    };

    let force = n.scale(f_n) + f_t;
    let nxft = n.cross(f_t);
    let mut torque_i = nxft.scale(-l_i);
    let mut torque_j = nxft.scale(-l_j);
    if law.rolling == RollingModel::Cdt {
        let rolls = f_e.gt(zero);
        let mu_f = F2::splat(law.mu_r) * f_e;
        let inv_dt = F2::splat(inv_dt);
        match law.cdt_form {
            CdtForm::Edem => {
                let (ii, ij) = pair(b.inertia);
                let ci = cdt_couple(mu_f * l_i, omega_i, ii, inv_dt);
                let cj = cdt_couple(mu_f * l_j, omega_j, ij, inv_dt);
                torque_i = V2::select(rolls, torque_i + ci, torque_i);
                torque_j = V2::select(rolls, torque_j + cj, torque_j);
            }
            CdtForm::Relative => {
                let w = omega_i - omega_j;
                let w_t = w - n.scale(w.dot(n));
                let (ki, kj) = pair(b.roll);
                let i_r = kj
                    .eq(F2::splat(f64::INFINITY))
                    .select(ki, ki * kj / (ki + kj));
                let c = cdt_couple(mu_f * r_star, w_t, i_r, inv_dt);
                torque_i = V2::select(rolls, torque_i + c, torque_i);
                torque_j = V2::select(rolls, torque_j - c, torque_j);
            }
        }
    }

    let (force, torque_i, torque_j, xi) = (
        force.lanes(),
        torque_i.lanes(),
        torque_j.lanes(),
        xi.lanes(),
    );
    let mut out = [None, None];
    for (k, h) in h.into_iter().enumerate() {
        if live.lane(k) {
            h.active = true;
            h.xi = xi[k];
            out[k] = Some((force[k], torque_i[k], torque_j[k]));
        } else {
            h.end();
        }
    }
    out
}

/// `contact::cdt_couple` in two lanes: `−M ω̂` with `|M| dt ≤ I|ω|` (§2.1 moment limiter), zero
/// for ω = 0.
#[inline(always)]
fn cdt_couple(magnitude: F2, omega: V2, inertia: F2, inv_dt: F2) -> V2 {
    let w2 = omega.norm_squared();
    let i_dt = inertia * inv_dt;
    let limited: M2 = (magnitude * magnitude).ge(i_dt * i_dt * w2);
    let s = if limited.all() {
        -i_dt
    } else {
        limited.select(-i_dt, -(magnitude / w2.sqrt()))
    };
    V2::select(w2.eq(F2::splat(0.0)), V2::zero(), omega.scale(s))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::dem::contact::{self, Geometry};
    use crate::dem::material::{Interaction, Material};
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    /// The scalar path of `forces::compute` for one in-range, unbonded pair.
    fn scalar(
        law: &PairLaw,
        b: &Bodies<'_>,
        (i, j): (usize, usize),
        h: &mut ContactHistory,
        dt: f64,
    ) -> Option<LaneOut> {
        let d = b.pos[i] - b.pos[j];
        let dist = d.norm_squared().sqrt();
        let n = d * (1.0 / dist);
        let (ri, rj) = (b.radius[i], b.radius[j]);
        let rsum = ri + rj;
        let delta = rsum - dist;
        let (mi, mj) = (b.mass[i], b.mass[j]);
        let g = Geometry {
            n,
            delta,
            r_star: ri * rj / rsum,
            m_star: mi * mj / (mi + mj),
            l_i: ri - 0.5 * delta,
            l_j: rj - 0.5 * delta,
            v_rel: b.vel[i] - b.vel[j],
            omega_i: b.omega[i],
            omega_j: b.omega[j],
            inertia_i: b.inertia[i],
            inertia_j: b.inertia[j],
            roll_i: b.roll[i],
            roll_j: b.roll[j],
        };
        contact::evaluate(law, &g, h, dt, 1.0 / dt).map(|cf| (cf.force, cf.torque_i, cf.torque_j))
    }

    fn bits(v: &Vec3) -> [u64; 3] {
        [v.x.to_bits(), v.y.to_bits(), v.z.to_bits()]
    }

    /// Random pairs around touching, spins from zero to large (both CDT branches, ω = 0),
    /// springs from zero to past the Coulomb cap (stick and slip), every law option this file
    /// covers: each lane equals the scalar evaluation bit for bit, history included.
    #[test]
    fn lanes_equal_scalar_path_bit_for_bit() {
        let mat = Material {
            density_kg_m3: 2600.0,
            shear_modulus_pa: 1e7,
            poisson: 0.3,
        };
        let mut rng = ChaCha8Rng::seed_from_u64(7);
        let mut checked = [0usize; 2];
        for case in 0..16 {
            let it = Interaction {
                damping_model: if case & 8 != 0 {
                    crate::dem::DampingModel::Tsuji
                } else {
                    crate::dem::DampingModel::Restitution
                },
                restitution: 0.4,
                static_friction: 0.5,
                rolling_friction: 0.1,
                rolling_model: if case & 1 == 0 {
                    RollingModel::Cdt
                } else {
                    RollingModel::None
                },
                cdt_form: if case & 2 == 0 {
                    CdtForm::Edem
                } else {
                    CdtForm::Relative
                },
                limit_force: case & 4 != 0,
                friction_cap: Some(if case & 4 != 0 {
                    FrictionCap::AbsNormal
                } else {
                    FrictionCap::PositiveNormal
                }),
                ..Default::default()
            };
            let law = PairLaw::new(&mat, &mat, &it.law("it").unwrap());
            assert!(batchable(&law));
            for _ in 0..2000 {
                let mut pos = vec![Vec3::zeros(); 4];
                let mut vel = vec![];
                let mut omega = vec![];
                let (mut radius, mut mass, mut inertia, mut roll) =
                    (vec![], vec![], vec![], vec![]);
                for _ in 0..4 {
                    let r: f64 = rng.gen_range(0.5e-3..1.5e-3);
                    let m = 2600.0 * 4.0 / 3.0 * std::f64::consts::PI * r * r * r;
                    radius.push(r);
                    mass.push(m);
                    inertia.push(0.4 * m * r * r);
                    roll.push(0.4 * m * r * r + m * r * r);
                    let spin = if rng.gen_bool(0.1) {
                        0.0
                    } else {
                        10f64.powf(rng.gen_range(-3.0..3.0))
                    };
                    let u = |rng: &mut ChaCha8Rng| rng.gen_range(-1.0..1.0);
                    vel.push(Vec3::new(u(&mut rng), u(&mut rng), u(&mut rng)) * 0.05);
                    omega.push(Vec3::new(u(&mut rng), u(&mut rng), u(&mut rng)) * spin);
                }
                for k in [1, 3] {
                    let dir = Vec3::new(
                        rng.gen_range(-1.0..1.0),
                        rng.gen_range(-1.0..1.0),
                        rng.gen_range(-1.0..1.0),
                    )
                    .normalize();
                    let gap = rng.gen_range(-0.05..0.01) * (radius[k] + radius[k - 1]);
                    pos[k - 1] = Vec3::new(0.01 * k as f64, 0.0, 0.0);
                    pos[k] = pos[k - 1] + dir * (radius[k] + radius[k - 1] + gap);
                }
                let bodies = Bodies {
                    pos: &pos,
                    vel: &vel,
                    omega: &omega,
                    radius: &radius,
                    mass: &mass,
                    inertia: &inertia,
                    roll: &roll,
                };
                let mut hist: Vec<ContactHistory> = (0..2)
                    .map(|_| ContactHistory {
                        xi: Vec3::new(
                            rng.gen_range(-1.0..1.0),
                            rng.gen_range(-1.0..1.0),
                            rng.gen_range(-1.0..1.0),
                        ) * 10f64.powf(rng.gen_range(-8.0..-4.0)),
                        active: true,
                        ..Default::default()
                    })
                    .collect();
                let mut reference = hist.clone();
                let ij = [(0, 1), (3, 2)];
                let dt = 2e-5;
                let [h0, h1] = &mut hist[..] else {
                    unreachable!()
                };
                let got = eval2(&law, &bodies, ij, [h0, h1], dt, 1.0 / dt);
                for k in 0..2 {
                    let want = scalar(&law, &bodies, ij[k], &mut reference[k], dt);
                    match (got[k], want) {
                        (Some(g), Some(w)) => {
                            assert_eq!(bits(&g.0), bits(&w.0), "force, case {case}");
                            assert_eq!(bits(&g.1), bits(&w.1), "torque_i, case {case}");
                            assert_eq!(bits(&g.2), bits(&w.2), "torque_j, case {case}");
                            checked[0] += 1;
                        }
                        (None, None) => checked[1] += 1,
                        _ => panic!("liveness differs, case {case}"),
                    }
                    assert_eq!(bits(&hist[k].xi), bits(&reference[k].xi), "xi, case {case}");
                    assert_eq!(hist[k].active, reference[k].active);
                }
            }
        }
        assert!(checked[0] > 10_000 && checked[1] > 1_000, "{checked:?}");
    }
}
