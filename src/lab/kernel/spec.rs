//! Reading a spec object into an experiment's typed, serde-derived spec, once.
//!
//! Every experiment has a raw spec type (`deny_unknown_fields`, every field with its default)
//! and reads it with [`parse_over`]: the spec is laid over the serialized defaults and the result
//! deserialized, so a typo is an error naming the field and a field left out keeps its default.
//!
//! **One merge rule** (deep): a table the spec gives is laid over the default table field by
//! field, at every depth, so `[walls.base] restitution = 0.2` changes that one value and keeps
//! every other default of `walls.base`. Arrays and scalars replace the default whole, and `null`
//! (JSON) keeps the default. Until this rule the repose test merged deep and the tensile test
//! shallow.
//!
//! Errors name the dotted field (`soil.radius_m`, `layers[2].layer`), the unknown key itself for
//! a typo, and the old name of a renamed field when the spec used it ([`Alias`]).

use serde::Serialize;
use serde::de::DeserializeOwned;
use serde_json::{Map, Value};

use crate::lab::LabError;

/// An old name of a field, still accepted. A spec may give either name, not both.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Alias {
    pub old: &'static str,
    pub new: &'static str,
}

/// The tensile test's old name `h` of the particle scaling factor.
pub const SCALING_FACTOR_ALIAS: Alias = Alias {
    old: "h",
    new: "scaling_factor",
};

/// A parsed spec and the names the spec used for aliased fields.
#[derive(Debug, Clone)]
pub struct Parsed<T> {
    pub value: T,
    /// For each alias of the call, the name the spec used (`new` when it gave neither).
    pub names: Vec<&'static str>,
}

impl<T> Parsed<T> {
    /// The name the spec used for the aliased field `new`.
    pub fn name_of(&self, aliases: &[Alias], new: &'static str) -> &'static str {
        aliases
            .iter()
            .zip(&self.names)
            .find(|(a, _)| a.new == new)
            .map_or(new, |(_, n)| *n)
    }
}

/// Lay `spec` (an object) over `defaults` (deep merge, see the module header) and deserialize
/// the result into `T`, renaming old field names first.
pub fn parse_over<T: DeserializeOwned + Serialize>(
    spec: &Value,
    defaults: &T,
    aliases: &[Alias],
) -> Result<Parsed<T>, LabError> {
    let given = spec
        .as_object()
        .ok_or_else(|| LabError::invalid("spec", "must be a table"))?;
    let mut given = given.clone();
    let mut names = Vec::with_capacity(aliases.len());
    for a in aliases {
        match given.remove(a.old) {
            Some(v) if given.contains_key(a.new) => {
                drop(v);
                return Err(LabError::invalid(
                    a.old,
                    format!("give {} or its old name {}, not both", a.new, a.old),
                ));
            }
            Some(v) => {
                given.insert(a.new.to_string(), v);
                names.push(a.old);
            }
            None => names.push(a.new),
        }
    }
    let mut base = serde_json::to_value(defaults).map_err(|e| LabError::Other(e.to_string()))?;
    merge(&mut base, &Value::Object(given));
    let value = from_value(base).map_err(|e| match e {
        LabError::Invalid { field, message } => {
            let field = aliases
                .iter()
                .zip(&names)
                .find(|(a, used)| a.old == **used && leads(&field, a.new))
                .map_or(field.clone(), |(a, used)| {
                    format!("{used}{}", &field[a.new.len()..])
                });
            LabError::Invalid { field, message }
        }
        other => other,
    })?;
    Ok(Parsed { value, names })
}

fn leads(field: &str, key: &str) -> bool {
    field == key
        || field
            .strip_prefix(key)
            .is_some_and(|rest| rest.starts_with('.') || rest.starts_with('['))
}

/// Deep merge of `over` into `base` (the one merge rule of every spec).
pub fn merge(base: &mut Value, over: &Value) {
    match (base, over) {
        (_, Value::Null) => {}
        (Value::Object(b), Value::Object(o)) => merge_maps(b, o),
        (b, o) => *b = o.clone(),
    }
}

fn merge_maps(base: &mut Map<String, Value>, over: &Map<String, Value>) {
    for (k, v) in over {
        match base.get_mut(k) {
            Some(slot) => merge(slot, v),
            None if v.is_null() => {}
            None => {
                base.insert(k.clone(), v.clone());
            }
        }
    }
}

/// Deserialize `value` into `T`, naming the offending field on error.
pub fn from_value<T: DeserializeOwned>(value: Value) -> Result<T, LabError> {
    serde_path_to_error::deserialize(value).map_err(|e| {
        let message = e.inner().to_string();
        let mut field = dotted(e.path());
        if let Some(key) = quoted_key(&message)
            && !(field == key || field.ends_with(&format!(".{key}")))
        {
            field = if field.is_empty() {
                key.to_string()
            } else {
                format!("{field}.{key}")
            };
        }
        LabError::invalid(if field.is_empty() { "spec" } else { &field }, message)
    })
}

/// `a.b[2].c` of a serde path (empty for the top level).
fn dotted(path: &serde_path_to_error::Path) -> String {
    use serde_path_to_error::Segment;
    let mut out = String::new();
    for s in path {
        match s {
            Segment::Seq { index } => out.push_str(&format!("[{index}]")),
            Segment::Map { key } | Segment::Enum { variant: key } => {
                if !out.is_empty() {
                    out.push('.');
                }
                out.push_str(key);
            }
            Segment::Unknown => {}
        }
    }
    out
}

/// The key of serde's "unknown field `x`" and "missing field `x`" messages, which name the
/// table (the path) but not the key.
fn quoted_key(message: &str) -> Option<&str> {
    let rest = message
        .strip_prefix("unknown field `")
        .or_else(|| message.strip_prefix("missing field `"))?;
    rest.split('`').next()
}

/// `Deref` from a checked config to the spec it holds in its `spec` field, so the config reads
/// the spec's checked fields directly (`cfg.rest`, `cfg.walls`).
/// With `settings = method`, also `Serialize` as the result's `settings`: the spec without the
/// covariate fields ([`RESOLVED_COVARIATES`]) and with the resolved values `method` lists.
macro_rules! reads_spec {
    ($config:ty => $spec:ty) => {
        impl std::ops::Deref for $config {
            type Target = $spec;
            fn deref(&self) -> &$spec {
                &self.spec
            }
        }
    };
    ($config:ty => $spec:ty, settings = $resolved:ident) => {
        $crate::lab::kernel::spec::reads_spec!($config => $spec);
        impl serde::Serialize for $config {
            fn serialize<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
                $crate::lab::kernel::spec::settings(
                    &self.spec,
                    &$crate::lab::kernel::spec::RESOLVED_COVARIATES,
                    self.$resolved(),
                )
                .serialize(s)
            }
        }
    };
}
pub(crate) use reads_spec;

/// The fields of a heap test's spec that its settings replace by what the parse resolved.
pub const RESOLVED_COVARIATES: [&str; 3] = ["experiment", "layer", "moisture"];

/// A checked config as its result records it (`settings`): the spec's own fields with `drop`
/// removed and the resolved values of `set` in place of what the spec gave.
pub fn settings<T: Serialize>(spec: &T, drop: &[&str], set: Vec<(&str, Value)>) -> Value {
    let mut v = serde_json::to_value(spec).unwrap_or(Value::Null);
    if let Some(o) = v.as_object_mut() {
        for k in drop {
            o.remove(*k);
        }
        for (k, x) in set {
            o.insert(k.to_string(), x);
        }
    }
    v
}

/// Refuse fields that the experiment sets itself (a value given there would be overwritten):
/// each entry is a JSON pointer into the spec and the reason, named in the error.
pub fn refuse_set(spec: &Value, fields: &[(&str, &str)]) -> Result<(), LabError> {
    for (pointer, why) in fields {
        if spec.pointer(pointer).is_some_and(|v| !v.is_null()) {
            let field = pointer.trim_start_matches('/').replace('/', ".");
            return Err(LabError::invalid(
                field,
                format!("is set by the experiment ({why}); leave it out"),
            ));
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use serde::Deserialize;
    use serde_json::json;

    #[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
    #[serde(deny_unknown_fields)]
    struct Inner {
        a: f64,
        b: f64,
    }

    #[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
    #[serde(deny_unknown_fields)]
    struct Outer {
        scaling_factor: f64,
        inner: Inner,
        list: Vec<u32>,
        maybe: Option<u32>,
    }

    fn defaults() -> Outer {
        Outer {
            scaling_factor: 2.0,
            inner: Inner { a: 1.0, b: 2.0 },
            list: vec![1, 2],
            maybe: None,
        }
    }

    #[test]
    fn deep_merge_keeps_the_defaults_a_table_leaves_out() {
        let p = parse_over(
            &json!({"inner": {"b": 5.0}, "list": [7], "maybe": 3}),
            &defaults(),
            &[],
        )
        .unwrap();
        assert_eq!(p.value.inner, Inner { a: 1.0, b: 5.0 });
        assert_eq!((p.value.list, p.value.maybe), (vec![7], Some(3)));
        let p = parse_over(&json!({"inner": null}), &defaults(), &[]).unwrap();
        assert_eq!(p.value, defaults());
    }

    #[test]
    fn errors_name_the_field() {
        let e = parse_over(&json!({"inner": {"c": 1}}), &defaults(), &[]).unwrap_err();
        assert!(
            matches!(&e, LabError::Invalid { field, .. } if field == "inner.c"),
            "{e}"
        );
        let e = parse_over(&json!({"colour": 1}), &defaults(), &[]).unwrap_err();
        assert!(
            matches!(&e, LabError::Invalid { field, .. } if field == "colour"),
            "{e}"
        );
        let e = parse_over(&json!({"inner": {"a": "x"}}), &defaults(), &[]).unwrap_err();
        assert!(
            matches!(&e, LabError::Invalid { field, .. } if field == "inner.a"),
            "{e}"
        );
    }

    #[test]
    fn an_alias_is_accepted_and_named_in_errors() {
        let aliases = [SCALING_FACTOR_ALIAS];
        let p = parse_over(&json!({"h": 4.0}), &defaults(), &aliases).unwrap();
        assert_eq!(p.value.scaling_factor, 4.0);
        assert_eq!(p.name_of(&aliases, "scaling_factor"), "h");
        let e = parse_over(&json!({"h": "x"}), &defaults(), &aliases).unwrap_err();
        assert!(
            matches!(&e, LabError::Invalid { field, .. } if field == "h"),
            "{e}"
        );
        let e =
            parse_over(&json!({"h": 1, "scaling_factor": 2}), &defaults(), &aliases).unwrap_err();
        assert!(e.to_string().contains("not both"), "{e}");
    }

    #[test]
    fn refused_fields_are_named() {
        let e = refuse_set(
            &json!({"bond": {"strength_seed": 3}}),
            &[("/bond/strength_seed", "from seed")],
        )
        .unwrap_err();
        assert!(
            matches!(&e, LabError::Invalid { field, .. } if field == "bond.strength_seed"),
            "{e}"
        );
    }
}
