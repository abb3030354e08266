//! Reading the Korla data file (`korla_2024.toml`: `[measured.repose]`, `[measured.mixture_repose]`,
//! `[measured.tensile]`) as a measurements file: one repose measurement per plough layer (mean of
//! the reported repeats, condition `layer` and `depth_mm` = layer midpoint), the mixture angle,
//! and the tensile peak force and distance at the test speed.

use serde_json::{Map, Value, json};

use super::GapError;
use super::measurements::{Measurement, MeasurementsFile, ResponseData};

fn num(v: &Value, field: &str) -> Result<f64, GapError> {
    v.as_f64()
        .ok_or_else(|| GapError::invalid(field, "must be a number"))
}

pub fn measurements_from_korla(v: &Value) -> Result<MeasurementsFile, GapError> {
    let measured = &v["measured"];
    let mut out = Vec::new();
    if let Some(rep) = measured.get("repose") {
        let n = rep.get("repeats").and_then(Value::as_u64).unwrap_or(1) as usize;
        let angles = rep
            .get("angle_deg")
            .and_then(Value::as_object)
            .ok_or_else(|| {
                GapError::invalid("measured.repose.angle_deg", "must be a table layer → angle")
            })?;
        for (layer, a) in angles {
            let mut c = Map::new();
            c.insert("layer".into(), json!(layer));
            if let Some(d) = super::measurements::numeric_covariate(&json!(layer)) {
                c.insert("depth_mm".into(), json!(d));
            }
            out.push(Measurement {
                id: format!("repose {layer}"),
                experiment: "repose".into(),
                conditions: c,
                responses: [(
                    "angle_deg".to_string(),
                    ResponseData::Summary {
                        mean: num(a, &format!("measured.repose.angle_deg.{layer}"))?,
                        n,
                        sd: None,
                    },
                )]
                .into_iter()
                .collect(),
                curve: None,
            });
        }
    }
    if let Some(mix) = measured.get("mixture_repose") {
        out.push(Measurement {
            id: "mixture".into(),
            experiment: "mixture_repose".into(),
            conditions: Map::new(),
            responses: [(
                "angle_deg".to_string(),
                ResponseData::Summary {
                    mean: num(&mix["angle_deg"], "measured.mixture_repose.angle_deg")?,
                    n: 1,
                    sd: None,
                },
            )]
            .into_iter()
            .collect(),
            curve: None,
        });
    }
    if let Some(t) = measured.get("tensile") {
        let mut c = Map::new();
        if let Some(s) = t.get("speed_mm_s") {
            c.insert("speed_mm_s".into(), s.clone());
        }
        let mut responses = std::collections::BTreeMap::new();
        for r in ["peak_force_n", "tensile_distance_mm"] {
            if let Some(x) = t.get(r) {
                responses.insert(
                    r.to_string(),
                    ResponseData::Summary {
                        mean: num(x, &format!("measured.tensile.{r}"))?,
                        n: 1,
                        sd: None,
                    },
                );
            }
        }
        out.push(Measurement {
            id: "tensile".into(),
            experiment: "tensile".into(),
            conditions: c,
            responses,
            curve: None,
        });
    }
    let mut file = MeasurementsFile {
        name: v["site"]["name"].as_str().map(String::from),
        measurements: out,
    };
    file.validate()?;
    Ok(file)
}
