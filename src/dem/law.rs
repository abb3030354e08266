//! The contact law of one material pair, composed of sub-model slots the way LIGGGHTS composes
//! `pair gran` (`model` / `tangential` / `rolling_friction` / `cohesion`): a normal model, its
//! damping, a tangential model, a rolling model and an optional bond (docs/physics.md §1–§4).
//!
//! Each slot that is fed a normal load names which one ([`FrictionLoad`], [`RollingLoad`]), so a
//! law states what it computes instead of leaving it to a sentinel. [`ContactLaw::validate`]
//! refuses the combinations that mean nothing (a load that only another normal model has, a JKR
//! law without surface energy); every range lives in the `check_*` functions below, which the
//! flat [`crate::dem::Interaction`] parameter sheet shares.
//!
//! The engine resolves a law once per material pair into the precomputed table the pair kernel
//! reads (`contact::PairLaw`), so the enum slots cost nothing in the inner loop.

use serde::{Deserialize, Serialize};

use super::DemError;
use super::bond::{self, BondParams};
use super::material::{AdhesiveLoad, CdtForm};

/// The contact law of one material pair (particle–particle or particle–wall).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ContactLaw {
    pub normal: Normal,
    pub damping: Damping,
    pub tangential: Tangential,
    pub rolling: Rolling,
    /// Bonded-particle parameters (docs/physics.md §4); `None`: the pair never bonds.
    pub bond: Option<BondParams>,
}

/// Normal elastic force (docs/physics.md §1.2, §3.1).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(tag = "model", rename_all = "snake_case", deny_unknown_fields)]
pub enum Normal {
    /// `F_n^e = 4/3 E* √R* δ^{3/2}`, acting while δ > 0 (docs/physics.md §1.2).
    Hertz,
    /// EDEM "Hertz–Mindlin with JKR" V1: `F_JKR = 4E*a³/(3R*) − 4√(πγE*) a^{3/2}`, acting down to
    /// the cut-off overlap δ_c < 0 (docs/physics.md §3.1).
    Jkr {
        /// Surface energy γ > 0 (J/m²).
        surface_energy_j_m2: f64,
        /// The load this normal hands to the Coulomb cap and the rolling law
        /// ([`FrictionLoad::Adhesive`], [`RollingLoad::Adhesive`]): one load for both, as
        /// docs/physics.md §3.1 prescribes.
        load: AdhesiveLoad,
        /// EDEM V1 (default; §3.1) or LAMMPS's hysteretic `jkr` (§3.2). Left out of the JSON at
        /// the default, so results and hashes of EDEM-V1 specs are unchanged.
        #[serde(default, skip_serializing_if = "JkrForm::is_edem_v1")]
        form: JkrForm,
    },
}

/// Which JKR algorithm the normal model runs (docs/physics.md §3.1, §3.2).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum JkrForm {
    /// EDEM "Hertz–Mindlin with JKR" V1: attracts from the cut-off δ_c on approach, stiffnesses
    /// from √(R*δ), no dashpot or tangential spring in the gap (§3.1).
    #[default]
    EdemV1,
    /// LAMMPS `pair granular jkr`: forms only at touch (δ > 0), then holds into the gap until the
    /// pull-off overlap `−(3π²γ²R*/(16E*²))^{1/3}`; stiffnesses `S_n = 2E*a`, `S_t = 8G*a` from
    /// the contact radius, dashpot and tangential spring over the whole range (§3.2).
    Hysteretic,
}

impl JkrForm {
    pub fn is_edem_v1(&self) -> bool {
        *self == JkrForm::EdemV1
    }
}

/// How the normal dashpot is tied to the restitution (docs/physics.md §1.2).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum DampingModel {
    /// EDEM: `γ_n = −2√(5/6) β √(S_n m*)`, `β = ln e/√(ln²e + π²)` (default).
    #[default]
    Restitution,
    /// LAMMPS `damping tsuji` (Tsuji 1992): `γ_n = √2·α(e) √(m* k_n)`, `k_n = (4/3)E*a`, with
    /// Tsuji's polynomial `α(e)` (§1.2). The tangential dashpot keeps demcal's ratio
    /// `γ_t = √(S_t/S_n) γ_n`.
    Tsuji,
}

impl DampingModel {
    pub fn is_restitution(&self) -> bool {
        *self == DampingModel::Restitution
    }
}

/// Normal and tangential dashpots tied to restitution (docs/physics.md §1.2, §1.3):
/// `β = ln e/√(ln²e + π²)`, `γ_n = −2√(5/6) β √(S_n m*)`, `γ_t = −2√(5/6) β √(S_t m*)`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Damping {
    /// Coefficient of restitution e ∈ (0, 1].
    pub restitution: f64,
    /// Clamp the total normal force so that damping never makes it more attractive than the
    /// elastic part (LIGGGHTS `limitForce`; raises the restitution at low e, docs/physics.md §1.2).
    pub limit_force: bool,
    /// The dashpot's form; left out of the JSON at the default (EDEM's β(e)).
    #[serde(default, skip_serializing_if = "DampingModel::is_restitution")]
    pub model: DampingModel,
}

/// Tangential force (docs/physics.md §1.3).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(tag = "model", rename_all = "snake_case", deny_unknown_fields)]
pub enum Tangential {
    /// Mindlin no-slip spring `S_t = 8G*√(R*δ)` with history ξ, dashpot while sticking, Coulomb
    /// cap `F_lim = μ_s · load` (docs/physics.md §1.3 steps 1–5).
    Mindlin {
        /// Sliding friction μ_s ≥ 0.
        friction: f64,
        /// The normal load of the Coulomb cap.
        load: FrictionLoad,
        /// Keep the magnitude of ξ when projecting it onto the new contact plane (Luding 2008
        /// eq. 17, LAMMPS; docs/physics.md §1.3 step 1 option "rescale").
        rescale: bool,
    },
}

/// The normal load the Coulomb cap multiplies by μ_s (docs/physics.md §1.3 note a, §3.1).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum FrictionLoad {
    /// `max(F_n, 0)` of the total normal force, damping included (Hertz only).
    PositiveNormal,
    /// `|F_n|` (LIGGGHTS parity; Hertz only).
    AbsNormal,
    /// The load of the JKR normal (the `load` of [`Normal::Jkr`]; JKR only): the net JKR force is ≈ 0 at
    /// rest and < 0 in tension, so a cap fed with it would let adhesive grains slide freely.
    Adhesive,
}

/// The normal load a rolling law sees (docs/physics.md §2, §3.1).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum RollingLoad {
    /// The elastic Hertz force `F_n^e` (EPSD stiffness `k_n = F_n^e/δ`; Hertz only).
    Elastic,
    /// The load of the JKR normal (the `load` of [`Normal::Jkr`], EPSD secant `k_n = (4/3)E*a`; JKR
    /// only). It acts in net tension and in the attractive gap too (docs/physics.md §3.1, §8 B12).
    Adhesive,
}

/// Rolling resistance (docs/physics.md §2).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(tag = "model", rename_all = "snake_case", deny_unknown_fields)]
pub enum Rolling {
    None,
    /// Type A, constant directional torque `|τ| = μ_r F l` with the moment limiter
    /// (docs/physics.md §2.1).
    ConstantTorque {
        /// Rolling friction μ_r ≥ 0.
        coefficient: f64,
        form: CdtForm,
        load: RollingLoad,
    },
    /// Type C, elastic–plastic spring–dashpot: `k_r = 2.25 k_n μ_r² R*²`, plastic limit
    /// `μ_r R* F`, dashpot `η_r · 2√(I_r k_r)` (docs/physics.md §2.2).
    ElasticPlastic {
        /// Rolling friction μ_r ≥ 0.
        coefficient: f64,
        /// Viscous damping ratio η_r ≥ 0; 0: no rolling dashpot.
        damping_ratio: f64,
        load: RollingLoad,
    },
    /// LAMMPS `rolling sds`: spring–dashpot–slider on the rolling displacement
    /// `ξ_r ← rot⊥(ξ_r) + R*(ω_rel × n) Δt`, `F_r = −k_roll ξ_r − γ_roll R*(ω_rel × n)`, capped at
    /// `μ_roll F_n,crit` (LAMMPS's critical normal force: `|F_n|` under Hertz, `|F_JKR + 2F_c|`
    /// under JKR), couple `R* n × F_r` (docs/physics.md §2.4).
    Sds {
        /// k_roll > 0 (N/m), at model size.
        stiffness_n_m: f64,
        /// γ_roll ≥ 0 (N·s/m), at model size.
        damping_n_s_m: f64,
        /// μ_roll ≥ 0.
        coefficient: f64,
    },
}

impl ContactLaw {
    /// Hertz normal, restitution damping without clamp, Mindlin friction capped by
    /// `μ_s max(F_n, 0)`, no rolling resistance, no bond: the plain EDEM Hertz–Mindlin contact
    /// (docs/physics.md §1). Every value is the caller's; nothing is defaulted but the options.
    pub fn hertz_mindlin(restitution: f64, friction: f64) -> ContactLaw {
        ContactLaw {
            normal: Normal::Hertz,
            damping: Damping {
                restitution,
                limit_force: false,
                model: DampingModel::Restitution,
            },
            tangential: Tangential::Mindlin {
                friction,
                load: FrictionLoad::PositiveNormal,
                rescale: false,
            },
            rolling: Rolling::None,
            bond: None,
        }
    }

    /// Hertz–Mindlin with JKR (docs/physics.md §3.1): as [`ContactLaw::hertz_mindlin`] with the
    /// JKR normal of surface energy `surface_energy_j_m2`, whose `load` the Coulomb cap sees.
    pub fn jkr_mindlin(
        restitution: f64,
        friction: f64,
        surface_energy_j_m2: f64,
        load: AdhesiveLoad,
    ) -> ContactLaw {
        ContactLaw {
            normal: Normal::Jkr {
                surface_energy_j_m2,
                load,
                form: JkrForm::EdemV1,
            },
            tangential: Tangential::Mindlin {
                friction,
                load: FrictionLoad::Adhesive,
                rescale: false,
            },
            ..ContactLaw::hertz_mindlin(restitution, friction)
        }
    }

    /// The same law with the rolling slot `rolling`.
    pub fn with_rolling(self, rolling: Rolling) -> ContactLaw {
        ContactLaw { rolling, ..self }
    }

    /// The same law with bonds of `params`.
    pub fn with_bond(self, params: BondParams) -> ContactLaw {
        ContactLaw {
            bond: Some(params),
            ..self
        }
    }

    /// The load the rolling slot must name under this law's normal model.
    pub fn rolling_load(&self) -> RollingLoad {
        match self.normal {
            Normal::Hertz => RollingLoad::Elastic,
            Normal::Jkr { .. } => RollingLoad::Adhesive,
        }
    }

    /// Surface energy of the JKR normal, 0 for Hertz.
    pub fn surface_energy_j_m2(&self) -> f64 {
        match self.normal {
            Normal::Hertz => 0.0,
            Normal::Jkr {
                surface_energy_j_m2,
                ..
            } => surface_energy_j_m2,
        }
    }

    /// Check every value and every combination, naming the offending field as
    /// `{field}.<slot>.<name>` with its allowed range or the value it must take.
    pub fn validate(&self, field: &str) -> Result<(), DemError> {
        check_restitution(
            &format!("{field}.damping.restitution"),
            self.damping.restitution,
        )?;
        let jkr = match self.normal {
            Normal::Hertz => false,
            Normal::Jkr {
                surface_energy_j_m2,
                ..
            } => {
                let f = format!("{field}.normal.surface_energy_j_m2");
                check_non_negative(&f, surface_energy_j_m2)?;
                if surface_energy_j_m2 == 0.0 {
                    return Err(DemError::invalid(
                        f,
                        "must be > 0 under the JKR normal (use the Hertz normal for no cohesion)",
                    ));
                }
                true
            }
        };
        let Tangential::Mindlin { friction, load, .. } = self.tangential;
        check_non_negative(&format!("{field}.tangential.friction"), friction)?;
        match (jkr, load) {
            (false, FrictionLoad::Adhesive) => {
                return Err(DemError::invalid(
                    format!("{field}.tangential.load"),
                    "adhesive needs the JKR normal; under Hertz use positive_normal or abs_normal",
                ));
            }
            (true, FrictionLoad::PositiveNormal | FrictionLoad::AbsNormal) => {
                return Err(DemError::invalid(
                    format!("{field}.tangential.load"),
                    "a cap on the total normal force means nothing under JKR (the net force is \
                     ≈ 0 at rest, docs/physics.md §3.1): must be adhesive",
                ));
            }
            _ => {}
        }
        let load = match self.rolling {
            Rolling::None => None,
            Rolling::ConstantTorque {
                coefficient, load, ..
            } => {
                check_non_negative(&format!("{field}.rolling.coefficient"), coefficient)?;
                Some(load)
            }
            Rolling::ElasticPlastic {
                coefficient,
                damping_ratio,
                load,
            } => {
                check_non_negative(&format!("{field}.rolling.coefficient"), coefficient)?;
                check_non_negative(&format!("{field}.rolling.damping_ratio"), damping_ratio)?;
                Some(load)
            }
            Rolling::Sds {
                stiffness_n_m,
                damping_n_s_m,
                coefficient,
            } => {
                check_positive(&format!("{field}.rolling.stiffness_n_m"), stiffness_n_m)?;
                check_non_negative(&format!("{field}.rolling.damping_n_s_m"), damping_n_s_m)?;
                check_non_negative(&format!("{field}.rolling.coefficient"), coefficient)?;
                None
            }
        };
        if let Some(load) = load {
            let want = self.rolling_load();
            if load != want {
                let (name, why) = match want {
                    RollingLoad::Elastic => ("elastic", "adhesive needs the JKR normal"),
                    RollingLoad::Adhesive => (
                        "adhesive",
                        "the net JKR force is ≈ 0 at rest and < 0 in tension (docs/physics.md \
                         §3.1, §8 B12)",
                    ),
                };
                return Err(DemError::invalid(
                    format!("{field}.rolling.load"),
                    format!("must be {name} under this normal model: {why}"),
                ));
            }
        }
        if let Some(b) = &self.bond {
            bond::validate(b, &format!("{field}.bond"))?;
        }
        Ok(())
    }
}

/// Restitution e ∈ (0, 1] (docs/physics.md §1.2: β needs ln e ≤ 0 and finite).
pub(crate) fn check_restitution(field: &str, e: f64) -> Result<(), DemError> {
    if e > 0.0 && e <= 1.0 {
        Ok(())
    } else {
        Err(DemError::invalid(
            field,
            format!("must lie in (0, 1], got {e}"),
        ))
    }
}

/// A finite value > 0 (the sds rolling stiffness: its slider divides by it).
pub(crate) fn check_positive(field: &str, v: f64) -> Result<(), DemError> {
    if v.is_finite() && v > 0.0 {
        Ok(())
    } else {
        Err(DemError::invalid(
            field,
            format!("must be finite and > 0, got {v}"),
        ))
    }
}

/// A finite value ≥ 0 (friction, rolling friction, damping ratio, surface energy).
pub(crate) fn check_non_negative(field: &str, v: f64) -> Result<(), DemError> {
    if v.is_finite() && v >= 0.0 {
        Ok(())
    } else {
        Err(DemError::invalid(
            field,
            format!("must be finite and >= 0, got {v}"),
        ))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn msg(law: &ContactLaw) -> String {
        law.validate("law").unwrap_err().to_string()
    }

    #[test]
    fn plain_laws_pass() {
        ContactLaw::hertz_mindlin(0.5, 0.5).validate("law").unwrap();
        ContactLaw::jkr_mindlin(0.5, 0.5, 1.0, AdhesiveLoad::Thornton)
            .with_rolling(Rolling::ElasticPlastic {
                coefficient: 0.1,
                damping_ratio: 0.3,
                load: RollingLoad::Adhesive,
            })
            .validate("law")
            .unwrap();
    }

    #[test]
    fn refuses_meaningless_combinations_naming_the_field() {
        let jkr = ContactLaw::jkr_mindlin(0.5, 0.5, 1.0, AdhesiveLoad::Repulsive);
        let capped = ContactLaw {
            tangential: Tangential::Mindlin {
                friction: 0.5,
                load: FrictionLoad::AbsNormal,
                rescale: false,
            },
            ..jkr.clone()
        };
        assert!(
            msg(&capped).contains("law.tangential.load"),
            "{}",
            msg(&capped)
        );
        let hertz_adhesive = ContactLaw {
            tangential: Tangential::Mindlin {
                friction: 0.5,
                load: FrictionLoad::Adhesive,
                rescale: false,
            },
            ..ContactLaw::hertz_mindlin(0.5, 0.5)
        };
        assert!(msg(&hertz_adhesive).contains("law.tangential.load"));
        let elastic_roll = jkr.clone().with_rolling(Rolling::ConstantTorque {
            coefficient: 0.1,
            form: CdtForm::Edem,
            load: RollingLoad::Elastic,
        });
        assert!(msg(&elastic_roll).contains("law.rolling.load"));
        let negative = ContactLaw::jkr_mindlin(0.5, 0.5, -1.0, AdhesiveLoad::Repulsive);
        assert!(msg(&negative).contains("law.normal.surface_energy_j_m2"));
        let zero = ContactLaw::jkr_mindlin(0.5, 0.5, 0.0, AdhesiveLoad::Repulsive);
        assert!(msg(&zero).contains("law.normal.surface_energy_j_m2"));
        for e in [0.0, 1.5, f64::NAN] {
            let law = ContactLaw::hertz_mindlin(e, 0.5);
            assert!(
                msg(&law).contains("law.damping.restitution"),
                "{}",
                msg(&law)
            );
            assert!(msg(&law).contains("(0, 1]"));
        }
        let law = ContactLaw::hertz_mindlin(0.5, 0.5).with_rolling(Rolling::ElasticPlastic {
            coefficient: 0.1,
            damping_ratio: -0.1,
            load: RollingLoad::Elastic,
        });
        assert!(msg(&law).contains("law.rolling.damping_ratio"));
    }

    #[test]
    fn serde_round_trip_names_the_slots() {
        let law = ContactLaw::jkr_mindlin(0.5, 0.5, 1.0, AdhesiveLoad::Thornton).with_rolling(
            Rolling::ConstantTorque {
                coefficient: 0.1,
                form: CdtForm::Relative,
                load: RollingLoad::Adhesive,
            },
        );
        let v = serde_json::to_value(&law).unwrap();
        assert_eq!(v["normal"]["model"], "jkr");
        assert_eq!(v["rolling"]["model"], "constant_torque");
        assert_eq!(v["tangential"]["load"], "adhesive");
        let back: ContactLaw = serde_json::from_value(v).unwrap();
        assert_eq!(back, law);
    }
}
