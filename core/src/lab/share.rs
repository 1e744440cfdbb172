//! The lab's setup as a URL fragment: `#system=cartpole&gains.energy_gain_v_per_j=6&seed=3`.
//!
//! Any serde type round-trips through a fragment. Only the fields that differ from the defaults are
//! written (dotted paths into the JSON form, values as JSON scalars, percent-encoded), so shared links
//! stay short and readable. Reading is strict because a fragment is untrusted input: every key must
//! name an existing setting, every value must have that setting's type, the whole must deserialize
//! and the fragment must stay within size limits — otherwise the caller gets a [`ShareError`] naming
//! the offending key and keeps its defaults.

use alloc::format;
use alloc::string::{String, ToString};
use alloc::vec::Vec;
use serde::de::DeserializeOwned;
use serde::Serialize;
use serde_json::Value;

/// Longest fragment accepted (bytes).
pub const MAX_FRAGMENT_LEN: usize = 8192;
/// Most `key=value` pairs accepted.
pub const MAX_PAIRS: usize = 256;

/// Why a fragment was rejected: the setting's key as the field (empty when the fragment as a whole
/// is wrong).
pub type ShareError = crate::error::FieldError;

fn err(key: Option<&str>, message: impl Into<String>) -> ShareError {
    ShareError::new(key.unwrap_or(""), message)
}

/// Encode the fields of `value` that differ from `defaults` as a fragment (without the `#`).
pub fn to_fragment<T: Serialize>(value: &T, defaults: &T) -> String {
    let (Ok(v), Ok(d)) = (serde_json::to_value(value), serde_json::to_value(defaults)) else {
        return String::new();
    };
    let mut pairs = Vec::new();
    diff_paths(&v, &d, &mut String::new(), &mut pairs);
    let mut out = String::new();
    for (k, val) in pairs {
        if !out.is_empty() {
            out.push('&');
        }
        percent_encode(&k, &mut out);
        out.push('=');
        let text = match &val {
            Value::String(s) => s.clone(),
            other => other.to_string(),
        };
        percent_encode(&text, &mut out);
    }
    out
}

fn diff_paths(v: &Value, d: &Value, prefix: &mut String, out: &mut Vec<(String, Value)>) {
    match (v, d) {
        (Value::Object(vm), Value::Object(dm)) => {
            for (k, vv) in vm {
                let len = prefix.len();
                if !prefix.is_empty() {
                    prefix.push('.');
                }
                prefix.push_str(k);
                match dm.get(k) {
                    Some(dv) => diff_paths(vv, dv, prefix, out),
                    None => flatten(vv, prefix, out),
                }
                prefix.truncate(len);
            }
        }
        (Value::Array(va), Value::Array(da)) if va.len() == da.len() => {
            for (i, (vv, dv)) in va.iter().zip(da).enumerate() {
                let len = prefix.len();
                prefix.push_str(&format!(".{i}"));
                diff_paths(vv, dv, prefix, out);
                prefix.truncate(len);
            }
        }
        _ if v == d => {}
        _ => flatten(v, prefix, out),
    }
}

fn flatten(v: &Value, prefix: &mut String, out: &mut Vec<(String, Value)>) {
    match v {
        Value::Object(m) => {
            for (k, vv) in m {
                let len = prefix.len();
                prefix.push('.');
                prefix.push_str(k);
                flatten(vv, prefix, out);
                prefix.truncate(len);
            }
        }
        Value::Array(a) => {
            for (i, vv) in a.iter().enumerate() {
                let len = prefix.len();
                prefix.push_str(&format!(".{i}"));
                flatten(vv, prefix, out);
                prefix.truncate(len);
            }
        }
        _ => out.push((prefix.clone(), v.clone())),
    }
}

/// Decode a fragment (with or without the leading `#`) over `defaults`.
pub fn from_fragment<T: Serialize + DeserializeOwned>(fragment: &str, defaults: &T) -> Result<T, ShareError> {
    let fragment = fragment.strip_prefix('#').unwrap_or(fragment);
    if fragment.len() > MAX_FRAGMENT_LEN {
        return Err(err(
            None,
            format!("the link's setup is {} bytes, more than the {MAX_FRAGMENT_LEN} allowed", fragment.len()),
        ));
    }
    let mut root = serde_json::to_value(defaults).map_err(|e| err(None, format!("defaults do not serialize: {e}")))?;
    let mut count = 0;
    for pair in fragment.split('&').filter(|p| !p.is_empty()) {
        count += 1;
        if count > MAX_PAIRS {
            return Err(err(None, format!("more than {MAX_PAIRS} settings in the link")));
        }
        let (k, v) = pair.split_once('=').ok_or_else(|| err(Some(pair), "expected key=value"))?;
        let key = percent_decode(k).ok_or_else(|| err(Some(k), "bad percent-encoding in the key"))?;
        let text = percent_decode(v).ok_or_else(|| err(Some(&key), "bad percent-encoding in the value"))?;
        set_path(&mut root, &key, &text)?;
    }
    serde_json::from_value(root).map_err(|e| err(None, format!("{e}")))
}

fn set_path(root: &mut Value, key: &str, text: &str) -> Result<(), ShareError> {
    let mut node = root;
    for part in key.split('.') {
        node = match node {
            Value::Object(m) => m.get_mut(part).ok_or_else(|| err(Some(key), "no such setting"))?,
            Value::Array(a) => {
                let i: usize = part.parse().map_err(|_| err(Some(key), "no such setting"))?;
                a.get_mut(i).ok_or_else(|| err(Some(key), "index out of range"))?
            }
            _ => return Err(err(Some(key), "no such setting")),
        };
    }
    let new = match node {
        Value::Number(n) => {
            let x: f64 =
                text.trim().parse().map_err(|_| err(Some(key), format!("expected a number, found `{text}`")))?;
            if !x.is_finite() {
                return Err(err(Some(key), format!("`{text}` is not a finite number")));
            }
            // A whole-number setting (a seed, a count) takes a whole number of its sign, said with its
            // key (the deserialisation below would refuse it too, without the key).
            let (t, want) = (text.trim(), if n.is_u64() { "a whole number ≥ 0" } else { "a whole number" });
            let whole = if n.is_u64() { t.parse::<u64>().is_ok() } else { !n.is_i64() || t.parse::<i64>().is_ok() };
            if !whole {
                return Err(err(Some(key), format!("expected {want}, found `{text}`")));
            }
            // Integers keep every digit (a seed up to 2⁶⁴ − 1 round-trips); the rest are f64.
            if let Ok(i) = text.trim().parse::<i64>() {
                Value::from(i)
            } else if let Ok(u) = text.trim().parse::<u64>() {
                Value::from(u)
            } else {
                serde_json::Number::from_f64(x).map(Value::Number).ok_or_else(|| err(Some(key), "not a number"))?
            }
        }
        Value::Bool(_) => match text {
            "true" => Value::Bool(true),
            "false" => Value::Bool(false),
            _ => return Err(err(Some(key), format!("expected true or false, found `{text}`"))),
        },
        Value::String(_) => {
            if text.len() > 256 {
                return Err(err(Some(key), "text value too long"));
            }
            Value::String(text.to_string())
        }
        Value::Null => {
            // An optional setting that is off by default: accept a scalar; deserialization checks it.
            if let Ok(u) = text.parse::<u64>() {
                Value::from(u)
            } else if let Ok(i) = text.parse::<i64>() {
                Value::from(i)
            } else if let Ok(x) = text.parse::<f64>() {
                serde_json::Number::from_f64(x).map(Value::Number).unwrap_or(Value::Null)
            } else if text == "true" || text == "false" {
                Value::Bool(text == "true")
            } else if text == "null" {
                Value::Null
            } else {
                Value::String(text.to_string())
            }
        }
        Value::Object(_) | Value::Array(_) => return Err(err(Some(key), "is a group of settings, not a value")),
    };
    *node = new;
    Ok(())
}

fn percent_encode(s: &str, out: &mut String) {
    for b in s.bytes() {
        if b.is_ascii_alphanumeric() || matches!(b, b'-' | b'_' | b'.' | b'~') {
            out.push(b as char);
        } else {
            out.push_str(&format!("%{b:02X}"));
        }
    }
}

fn percent_decode(s: &str) -> Option<String> {
    let bytes = s.as_bytes();
    let mut out = Vec::with_capacity(bytes.len());
    let mut i = 0;
    while i < bytes.len() {
        match bytes[i] {
            b'%' => {
                let hex = core::str::from_utf8(bytes.get(i + 1..i + 3)?).ok()?;
                out.push(u8::from_str_radix(hex, 16).ok()?);
                i += 3;
            }
            b'+' => {
                out.push(b' ');
                i += 1;
            }
            b => {
                out.push(b);
                i += 1;
            }
        }
    }
    String::from_utf8(out).ok()
}
