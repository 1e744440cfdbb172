//! Setup links (`lab_core::lab::share`): only changes are written, hostile fragments are refused by key.

use lab_core::lab::share::*;
use serde::Deserialize;
use serde::Serialize;

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct Inner {
    gain: f64,
    steps: u32,
    on: bool,
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct Setup {
    system: String,
    inner: Inner,
    pair: [f64; 2],
    ghost: Option<String>,
}

fn defaults() -> Setup {
    Setup { system: "furuta".into(), inner: Inner { gain: 1.5, steps: 10, on: false }, pair: [0.0, 1.0], ghost: None }
}

#[test]
fn only_changes_are_written_and_read_back() {
    let d = defaults();
    assert_eq!(to_fragment(&d, &d), "");
    let mut s = d.clone();
    s.system = "cart pole".into();
    s.inner.gain = 6.25;
    s.pair[1] = -2.0;
    s.ghost = Some("delan".into());
    let f = to_fragment(&s, &d);
    // Keys come out in sorted order (serde_json maps are ordered by key).
    assert_eq!(f, "ghost=delan&inner.gain=6.25&pair.1=-2.0&system=cart%20pole");
    assert_eq!(from_fragment(&format!("#{f}"), &d).unwrap(), s);
}

#[test]
fn hostile_fragments_are_rejected_with_the_key() {
    let d = defaults();
    let e = from_fragment("inner.gian=3", &d).unwrap_err();
    assert_eq!(e.field, "inner.gian");
    let e = from_fragment("inner.gain=abc", &d).unwrap_err();
    assert!(e.to_string().contains("expected a number"), "{e}");
    assert!(from_fragment("inner.gain=NaN", &d).is_err());
    assert!(from_fragment("inner.gain=1e999", &d).is_err());
    // A whole-number setting's error names its key (serde's alone did not).
    for bad in ["inner.steps=-4", "inner.steps=2.5"] {
        let e = from_fragment(bad, &d).unwrap_err();
        assert!(e.to_string().contains("inner.steps") && e.to_string().contains("whole number"), "{bad}: {e}");
    }
    assert_eq!(from_fragment("inner.steps=12", &d).unwrap().inner.steps, 12);
    assert!(from_fragment("inner=3", &d).is_err());
    assert!(from_fragment("pair.7=1", &d).is_err());
    assert!(from_fragment("inner.on=yes", &d).is_err());
    assert!(from_fragment("%zz=1", &d).is_err());
    assert!(from_fragment(&"a=1&".repeat(3000), &d).is_err());
    assert!(from_fragment("noequals", &d).is_err());
}

/// A settings file (`lab_core::patch`, every `--params`/`--gains`/`--config` file) with `2.5` or `-1` for a
/// whole-number field was refused by serde without the field's path (`invalid type: floating point
/// 2.5, expected u32`); the error now names it.
#[test]
fn regression_a_settings_file_names_a_whole_number_field_it_refuses() {
    let d = defaults();
    for bad in [r#"{"inner": {"steps": 2.5}}"#, r#"{"inner": {"steps": -1}}"#] {
        let e = lab_core::patch::load_over(&d, bad).unwrap_err();
        assert_eq!(e.field, "inner.steps", "{bad}: {e}");
        assert!(e.message.contains("whole number"), "{bad}: {e}");
    }
    assert_eq!(lab_core::patch::load_over(&d, r#"{"inner": {"steps": 7, "gain": 2}}"#).unwrap().inner.steps, 7);
    // A float field still takes a whole number.
    assert_eq!(lab_core::patch::load_over(&d, r#"{"inner": {"gain": 2}}"#).unwrap().inner.gain, 2.0);
}
