//! The data set's CSV (`lab_core::dataset`): bit-exact round trips, column order, errors naming line and
//! column.

use lab_core::dataset::*;

fn example() -> Dataset<2> {
    Dataset {
        samples: (0..5)
            .map(|i| {
                let t = i as f64 * 0.002;
                Sample { t, q: [t, -t], dq: [0.1, 1e-9], ddq: [3.0, -2.5], tau: [0.01 * t, 0.0] }
            })
            .collect(),
        extras: std::vec![ExtraColumn { name: "voltage".into(), values: std::vec![1.0, 2.0, 3.0, 4.0, 0.5] }],
        comments: std::vec!["system=furuta".into()],
    }
}

#[test]
fn round_trip_is_bit_exact() {
    let d = example();
    let back = Dataset::<2>::from_csv(&d.to_csv()).unwrap();
    assert_eq!(back, d);
}

#[test]
fn unknown_columns_and_reordering_are_accepted() {
    let text = "# hello\ntau1,t,q0,q1,dq0,dq1,ddq0,ddq1,tau0,mode\n0,0,1,2,3,4,5,6,7,balance\n";
    let d = Dataset::<2>::from_csv(text).unwrap();
    assert_eq!(d.samples[0].q, [1.0, 2.0]);
    assert_eq!(d.samples[0].tau, [7.0, 0.0]);
    assert!(d.extra("mode").unwrap()[0].is_nan());
}

#[test]
fn bad_cell_names_line_and_column() {
    let text = "t,q0,q1,dq0,dq1,ddq0,ddq1,tau0,tau1\n0,0,0,0,0,0,0,0,0\n0.002,0,0,abc,0,0,0,0,0\n";
    let e = Dataset::<2>::from_csv(text).unwrap_err();
    assert_eq!(e.line, 3);
    assert_eq!(e.column.as_deref(), Some("dq0"));
    assert!(e.to_string().contains("line 3, column `dq0`"), "{e}");
}

#[test]
fn missing_column_and_wrong_field_count_are_reported() {
    let e = Dataset::<2>::from_csv("t,q0,q1\n").unwrap_err();
    assert_eq!(e.column.as_deref(), Some("dq0"));
    let e = Dataset::<2>::from_csv("t,q0,q1,dq0,dq1,ddq0,ddq1,tau0,tau1\n1,2\n").unwrap_err();
    assert_eq!(e.line, 2);
    let e = Dataset::<2>::from_csv("").unwrap_err();
    assert!(e.to_string().contains("no header"));
}
