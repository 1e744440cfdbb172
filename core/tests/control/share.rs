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
    assert!(from_fragment("inner.steps=-4", &d).is_err(), "u32 cannot be negative");
    assert!(from_fragment("inner=3", &d).is_err());
    assert!(from_fragment("pair.7=1", &d).is_err());
    assert!(from_fragment("inner.on=yes", &d).is_err());
    assert!(from_fragment("%zz=1", &d).is_err());
    assert!(from_fragment(&"a=1&".repeat(3000), &d).is_err());
    assert!(from_fragment("noequals", &d).is_err());
}
