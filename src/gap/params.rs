//! Parameter points of the analysis: the calibrated parameters that are refitted (one slot per
//! parameter and group actually measured) plus the mechanism values, and their resolution into
//! the concrete values one measured condition is simulated with.

use std::collections::BTreeMap;

use serde::Serialize;

use super::measurements::{Measurement, numeric_covariate};
use super::mechanism::{Mapping, MechanismValues, Registry};
use super::model::{Model, group_name};

/// One refittable number: a calibrated parameter, or one group's value of a grouped parameter.
#[derive(Debug, Clone, Serialize)]
pub struct Slot {
    pub param: String,
    pub group: Option<String>,
    pub lower: f64,
    pub upper: f64,
    pub step: f64,
}

impl Slot {
    pub fn label(&self) -> String {
        match &self.group {
            Some(g) => format!("{}[{g}]", self.param),
            None => self.param.clone(),
        }
    }
}

#[derive(Debug, Clone, Serialize)]
pub struct Layout {
    pub slots: Vec<Slot>,
}

/// Values of every slot plus the mechanisms switched on.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Point {
    pub slots: Vec<f64>,
    pub mechanisms: MechanismValues,
}

impl Point {
    /// Bitwise identity of the point (cache key part).
    pub fn key(&self) -> Vec<u64> {
        let mut k: Vec<u64> = self.slots.iter().map(|v| v.to_bits()).collect();
        for (name, v) in &self.mechanisms {
            if *v != 0.0 {
                k.push(
                    name.len() as u64
                        ^ name
                            .bytes()
                            .fold(0u64, |h, b| h.wrapping_mul(131).wrapping_add(b as u64)),
                );
                k.push(v.to_bits());
            }
        }
        k
    }

    pub fn with_mechanism(&self, name: &str, value: f64) -> Point {
        let mut p = self.clone();
        p.mechanisms.insert(name.to_string(), value);
        p
    }
}

impl Layout {
    /// Slots for every calibrated parameter (and every group of it that the data measure).
    pub fn new(model: &Model, data: &[Measurement]) -> Layout {
        let mut slots = Vec::new();
        for (name, p) in &model.parameters {
            if !p.calibrated || !data.iter().any(|m| p.applies_to(&m.experiment)) {
                continue;
            }
            let step = p.fd_step();
            match &p.by {
                None => slots.push(Slot {
                    param: name.clone(),
                    group: None,
                    lower: p.lower,
                    upper: p.upper,
                    step,
                }),
                Some(by) => {
                    for g in p.values.keys() {
                        let measured = data.iter().any(|m| {
                            p.applies_to(&m.experiment)
                                && m.conditions.get(by).map(group_name).as_deref() == Some(g)
                        });
                        if measured {
                            slots.push(Slot {
                                param: name.clone(),
                                group: Some(g.clone()),
                                lower: p.lower,
                                upper: p.upper,
                                step,
                            });
                        }
                    }
                }
            }
        }
        Layout { slots }
    }

    /// The model as given.
    pub fn baseline(&self, model: &Model) -> Point {
        let slots = self
            .slots
            .iter()
            .map(|s| {
                let p = &model.parameters[&s.param];
                match &s.group {
                    Some(g) => p.values[g],
                    None => p.value.unwrap_or(f64::NAN),
                }
            })
            .collect();
        Point {
            slots,
            mechanisms: model.mechanism_values.clone(),
        }
    }

    /// The parameter values and spec-mechanism values one measurement is simulated with.
    pub fn resolve(
        &self,
        model: &Model,
        registry: &Registry,
        point: &Point,
        m: &Measurement,
    ) -> (BTreeMap<String, f64>, MechanismValues) {
        let mut params = BTreeMap::new();
        for (name, p) in &model.parameters {
            if !p.applies_to(&m.experiment) {
                continue;
            }
            let group =
                p.by.as_ref()
                    .and_then(|by| m.conditions.get(by))
                    .map(group_name);
            let slot = self
                .slots
                .iter()
                .position(|s| &s.param == name && s.group == group);
            let v = match (slot, &group) {
                (Some(i), _) => point.slots[i],
                (None, Some(g)) => match p.values.get(g) {
                    Some(v) => *v,
                    None => continue,
                },
                (None, None) => match p.value {
                    Some(v) => v,
                    None => continue,
                },
            };
            params.insert(name.clone(), v);
        }
        let mut mechs = MechanismValues::new();
        for (name, &theta) in &point.mechanisms {
            if theta == 0.0 {
                continue;
            }
            let Some(mech) = registry.get(name) else {
                continue;
            };
            if !mech.acts_on(m) {
                continue;
            }
            match &mech.mapping {
                Mapping::Spec { .. } => {
                    mechs.insert(name.clone(), theta);
                }
                Mapping::ParameterShift {
                    parameter,
                    covariate,
                    ..
                } => {
                    let c = m
                        .conditions
                        .get(covariate)
                        .and_then(numeric_covariate)
                        .unwrap_or(0.0);
                    if let Some(v) = params.get_mut(parameter) {
                        *v += theta * mech.shift_per_unit(c);
                        // The shifted value stays a valid value of the parameter (a surface
                        // energy never turns negative at the shallow end of a steep law).
                        if let Some(def) = model.parameters.get(parameter) {
                            *v = v.clamp(def.lower, def.upper);
                        }
                    }
                }
            }
        }
        (params, mechs)
    }
}
