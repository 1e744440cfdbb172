//! Partial JSON over defaults: the loader every user-editable settings file goes through.
//!
//! A settings type (plant configuration, controller gains, …) is plain serde data with complete
//! defaults. A user's file may give only the fields it wants to change; [`load_over`] lays it over a
//! base value field by field (nested objects merge), and rejects — naming the field's dotted path —
//! any key the base does not have, a value of another JSON type than the base's, or an array of
//! another length. So a typo such as `energy_gian` is an error `swing_up.energy_gian: unknown field
//! (expected one of: …)`, never silently ignored.

use alloc::format;
use alloc::string::{String, ToString};
use alloc::vec::Vec;
use serde::de::DeserializeOwned;
use serde::Serialize;
use serde_json::Value;

/// A settings file that does not fit its type: the dotted path of the field (`swing_up.energy_gain`,
/// `stiction[0].coulomb`; empty for the document as a whole) and what is wrong.
pub type PatchError = crate::error::FieldError;

/// Parse `text` as a JSON object (the error says where it is malformed).
pub fn parse_object(text: &str) -> Result<Value, PatchError> {
    let patch: Value =
        serde_json::from_str(text).map_err(|e| PatchError { field: String::new(), message: e.to_string() })?;
    if !patch.is_object() {
        return Err(PatchError { field: String::new(), message: "expected a JSON object".into() });
    }
    Ok(patch)
}

/// Lay the JSON object `patch` over `base` and deserialise the result (see the module docs).
pub fn apply<T: Serialize + DeserializeOwned>(base: &T, patch: Value) -> Result<T, PatchError> {
    let mut merged =
        serde_json::to_value(base).map_err(|e| PatchError { field: String::new(), message: e.to_string() })?;
    merge_checked(&mut merged, patch, "")?;
    serde_json::from_value(merged).map_err(|e| PatchError { field: String::new(), message: e.to_string() })
}

/// Parse `text` and lay it over `base` ([`parse_object`] then [`apply`]).
pub fn load_over<T: Serialize + DeserializeOwned>(base: &T, text: &str) -> Result<T, PatchError> {
    apply(base, parse_object(text)?)
}

/// Merge `patch` into `base` in place, requiring every key of `patch` to exist in `base` with a value
/// of the same JSON type (arrays of the same length); `path` prefixes the paths in errors.
pub fn merge_checked(base: &mut Value, patch: Value, path: &str) -> Result<(), PatchError> {
    let kind = |v: &Value| match v {
        Value::Null => "null",
        Value::Bool(_) => "a boolean",
        Value::Number(_) => "a number",
        Value::String(_) => "a string",
        Value::Array(_) => "an array",
        Value::Object(_) => "an object",
    };
    let here = |p: &str| if p.is_empty() { "(top level)".to_string() } else { p.to_string() };
    match (base, patch) {
        (Value::Object(b), Value::Object(p)) => {
            for (k, v) in p {
                let sub = if path.is_empty() { k.clone() } else { format!("{path}.{k}") };
                match b.get_mut(&k) {
                    Some(slot) => merge_checked(slot, v, &sub)?,
                    None => {
                        let mut known: Vec<&str> = b.keys().map(String::as_str).collect();
                        known.sort_unstable();
                        return Err(PatchError {
                            field: sub,
                            message: format!("unknown field (expected one of: {})", known.join(", ")),
                        });
                    }
                }
            }
            Ok(())
        }
        (Value::Array(b), Value::Array(p)) => {
            if b.len() != p.len() {
                return Err(PatchError {
                    field: here(path),
                    message: format!("expected an array of {} elements, found {}", b.len(), p.len()),
                });
            }
            for (i, (slot, v)) in b.iter_mut().zip(p).enumerate() {
                merge_checked(slot, v, &format!("{path}[{i}]"))?;
            }
            Ok(())
        }
        // A whole-number field takes a whole number of its sign (serde refuses `2.5` or `-1` for a
        // `u32` too, but without the field's path).
        (Value::Number(b), Value::Number(p)) if (b.is_u64() && !p.is_u64()) || (b.is_i64() && !p.is_i64()) => {
            let want = if b.is_u64() { "a whole number ≥ 0" } else { "a whole number" };
            Err(PatchError { field: here(path), message: format!("expected {want}, found {p}") })
        }
        (slot @ Value::Number(_), v @ Value::Number(_))
        | (slot @ Value::Bool(_), v @ Value::Bool(_))
        | (slot @ Value::String(_), v @ Value::String(_)) => {
            *slot = v;
            Ok(())
        }
        (b, p) => Err(PatchError { field: here(path), message: format!("expected {}, found {}", kind(b), kind(&p)) }),
    }
}
