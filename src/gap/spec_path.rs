//! Paths into JSON specs: how conditions, calibrated parameters and mechanism parameters are
//! written into an experiment template. One syntax serves campaigns, gap models and synth
//! plans: the RFC 6901 JSON pointer (`/interactions/2/restitution`, `~1` for `/` and `~0` for
//! `~` inside a key), as in a campaign's factors. The older dotted form
//! (`interactions[2].restitution`) is accepted as an alias, so existing model files keep working.
//! Setting a path creates missing objects along the way; array elements must exist.

use serde_json::Value;

use super::GapError;

#[derive(Debug, Clone, PartialEq)]
enum Step {
    Key(String),
    Index(usize),
    /// A pointer token: an index where the value it meets is an array, else a key (RFC 6901 §4).
    Token(String),
}

/// A step as it applies to the value it meets.
enum Resolved<'a> {
    Key(&'a str),
    Index(usize),
}

impl Step {
    fn resolve(&self, at: &Value) -> Resolved<'_> {
        match self {
            Step::Key(k) => Resolved::Key(k),
            Step::Index(i) => Resolved::Index(*i),
            Step::Token(t) => match (at.is_array(), t.parse::<usize>()) {
                (true, Ok(i)) => Resolved::Index(i),
                _ => Resolved::Key(t),
            },
        }
    }
}

fn parse(path: &str, field: &str) -> Result<Vec<Step>, GapError> {
    if path.is_empty() {
        return Err(GapError::invalid(field, "empty spec path"));
    }
    if let Some(rest) = path.strip_prefix('/') {
        return rest
            .split('/')
            .map(|t| {
                if t.is_empty() {
                    return Err(GapError::invalid(
                        field,
                        format!("JSON pointer {path:?} has an empty token"),
                    ));
                }
                Ok(Step::Token(t.replace("~1", "/").replace("~0", "~")))
            })
            .collect();
    }
    let mut steps = Vec::new();
    for part in path.split('.') {
        let (key, mut rest) = match part.find('[') {
            Some(i) => (&part[..i], &part[i..]),
            None => (part, ""),
        };
        if key.is_empty() && rest.is_empty() {
            return Err(GapError::invalid(
                field,
                format!("spec path {path:?} has an empty component"),
            ));
        }
        if !key.is_empty() {
            steps.push(Step::Key(key.to_string()));
        }
        while !rest.is_empty() {
            let close = rest.find(']').ok_or_else(|| {
                GapError::invalid(field, format!("spec path {path:?}: unclosed `[`"))
            })?;
            let idx: usize = rest[1..close].parse().map_err(|_| {
                GapError::invalid(
                    field,
                    format!("spec path {path:?}: index must be a non-negative integer"),
                )
            })?;
            steps.push(Step::Index(idx));
            rest = &rest[close + 1..];
            if !rest.is_empty() && !rest.starts_with('[') {
                return Err(GapError::invalid(
                    field,
                    format!("spec path {path:?}: unexpected text after `]`"),
                ));
            }
        }
    }
    Ok(steps)
}

/// Check a path's syntax (used when validating model files).
pub fn check(path: &str, field: &str) -> Result<(), GapError> {
    parse(path, field).map(|_| ())
}

/// The value at `path`, if present.
pub fn get<'a>(spec: &'a Value, path: &str) -> Option<&'a Value> {
    let steps = parse(path, "path").ok()?;
    let mut cur = spec;
    for s in &steps {
        cur = match s.resolve(cur) {
            Resolved::Key(k) => cur.get(k)?,
            Resolved::Index(i) => cur.get(i)?,
        };
    }
    Some(cur)
}

/// Write `value` at `path`, creating objects for missing keys.
pub fn set(spec: &mut Value, path: &str, value: Value, field: &str) -> Result<(), GapError> {
    let steps = parse(path, field)?;
    let mut cur = spec;
    for s in &steps {
        cur = match s.resolve(cur) {
            Resolved::Key(k) => {
                if cur.is_null() {
                    *cur = Value::Object(Default::default());
                }
                let obj = cur.as_object_mut().ok_or_else(|| {
                    GapError::invalid(
                        field,
                        format!("spec path {path:?}: `{k}` is not inside an object"),
                    )
                })?;
                obj.entry(k.to_string()).or_insert(Value::Null)
            }
            Resolved::Index(i) => {
                let arr = cur.as_array_mut().ok_or_else(|| {
                    GapError::invalid(
                        field,
                        format!("spec path {path:?}: `[{i}]` is not inside an array"),
                    )
                })?;
                let len = arr.len();
                arr.get_mut(i).ok_or_else(|| {
                    GapError::invalid(
                        field,
                        format!("spec path {path:?}: index {i} out of range (array has {len})"),
                    )
                })?
            }
        };
    }
    *cur = value;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use serde_json::json;

    #[test]
    fn set_creates_objects_and_indexes_arrays() {
        let mut v = json!({"interactions": [{"e": 0.1}, {"e": 0.2}]});
        set(&mut v, "materials.soil.surface_energy", json!(0.8), "f").unwrap();
        set(&mut v, "interactions[1].e", json!(0.5), "f").unwrap();
        assert_eq!(v["materials"]["soil"]["surface_energy"], json!(0.8));
        assert_eq!(get(&v, "interactions[1].e"), Some(&json!(0.5)));
        assert!(set(&mut v, "interactions[5].e", json!(1), "f").is_err());
        assert!(check("a..b", "f").is_err());
    }

    #[test]
    fn json_pointers_and_dotted_paths_reach_the_same_fields() {
        let mut v = json!({"interactions": [{"e": 0.1}, {"e": 0.2}], "a/b": {"~k": 1}});
        set(&mut v, "/interactions/1/e", json!(0.5), "f").unwrap();
        assert_eq!(get(&v, "interactions[1].e"), Some(&json!(0.5)));
        set(&mut v, "/materials/soil/surface_energy", json!(0.8), "f").unwrap();
        assert_eq!(get(&v, "materials.soil.surface_energy"), Some(&json!(0.8)));
        assert_eq!(get(&v, "/a~1b/~0k"), Some(&json!(1)));
        set(&mut v, "/materials/0", json!(2), "f").unwrap();
        assert_eq!(
            v["materials"]["0"],
            json!(2),
            "a numeric token on an object is a key"
        );
        assert!(set(&mut v, "/interactions/5/e", json!(1), "f").is_err());
        assert!(check("/a//b", "f").is_err());
    }
}
