//! Regression tests for the holes found when the lab was tried as a hostile user would (issue 13):
//! each test is named after the defect it pins, and runs natively and in wasm.

use crate::delan_common;

use lab_core::any_model::load_model_file;
use lab_core::dataset::Dataset;
use lab_core::delan::config::{JointFeature, TrainConfig};
use lab_core::delan::file::DelanFile;
use lab_core::delan::train::{Serial, Trainer};
use lab_core::lab::{Lab, Setup};
use lab_core::systems::{AnalyticModel, System};

fn small_config(seed: u64) -> TrainConfig {
    let mut c = TrainConfig { steps: 50, seed, batch_size: 64, ..TrainConfig::default() };
    c.architecture.hidden = vec![16, 16];
    c.energy_clamp.energy_j = 0.03;
    c
}

/// A small, briefly trained Furuta DeLaN's file.
fn furuta_file() -> DelanFile {
    let data = delan_common::furuta_exploration(2.0, 1, 5e-4);
    let mut t = Trainer::<f64, 2>::new(&small_config(3), &data, None).unwrap();
    t.run(20, &mut Serial { shards: 1 });
    t.model_file(Default::default())
}

lab_testkit::lab_test! {
    fn regression_a_model_file_declaring_a_huge_network_is_refused_before_any_allocation() {
        // 1000 layers of 4096 (≈ 1.7e10 parameters) in a 7 kB file: refused from the architecture alone.
        let mut f = furuta_file();
        f.architecture.hidden = vec![4096; 1000];
        let e = DelanFile::from_json(&f.to_json()).unwrap().to_model::<f64, 2>().unwrap_err();
        assert_eq!(e.field, "architecture.hidden", "{e}");
        assert!(e.to_string().contains("at most 16 hidden layers"), "{e}");
        // Within the depth limit but past the parameter limit (3 × 4096² ≈ 5e7).
        f.architecture.hidden = vec![4096; 3];
        let e = DelanFile::from_json(&f.to_json()).unwrap().to_model::<f64, 2>().unwrap_err();
        assert!(e.to_string().contains("more than 2000000 parameters"), "{e}");
        // The shape is checked against the weights before the network is built.
        f.architecture.hidden = vec![16, 17];
        let e = DelanFile::from_json(&f.to_json()).unwrap().to_model::<f64, 2>().unwrap_err();
        assert!(e.field.starts_with("weights.layers[1]"), "{e}");
        // The same through the one loader the page and the CLI use, and through a training config.
        let mut f = furuta_file();
        f.architecture.hidden = vec![4096; 1000];
        assert!(load_model_file(&f.to_json(), System::Furuta).is_err());
        let mut c = small_config(1);
        c.architecture.hidden = vec![4096; 1000];
        let data = delan_common::furuta_exploration(1.0, 1, 5e-4);
        assert_eq!(Trainer::<f32, 2>::new(&c, &data, None).unwrap_err().field, "architecture.hidden");
    }

    fn regression_a_model_of_the_other_system_is_refused() {
        let f = furuta_file();
        assert_eq!(f.system.as_deref(), Some("furuta"), "files record their system");
        let e = load_model_file(&f.to_json(), System::Cartpole).unwrap_err();
        assert_eq!(e.field, "system", "{e}");
        assert!(e.to_string().contains("furuta") && e.to_string().contains("cartpole"), "{e}");
        // A file without the field (written before it existed): the inputs tell.
        let mut old = f.clone();
        old.system = None;
        assert_eq!(load_model_file(&old.to_json(), System::Cartpole).unwrap_err().field, "system");
        assert!(load_model_file(&old.to_json(), System::Furuta).is_ok());
        // A file whose system contradicts its inputs.
        let mut liar = f.clone();
        liar.system = Some("cartpole".into());
        let e = load_model_file(&liar.to_json(), System::Cartpole).unwrap_err();
        assert!(e.to_string().contains("inputs"), "{e}");
        let mut cart = f;
        cart.architecture.features = vec![JointFeature::Prismatic, JointFeature::Revolute];
        cart.system = None;
        assert!(load_model_file(&cart.to_json(), System::Furuta).is_err());
    }

    fn regression_a_model_that_loads_but_cannot_run_is_refused() {
        let mut f = furuta_file();
        // A weight finite in the file but beyond the network's f32 range: named as such.
        f.weights.head.bias[0] = 1e300;
        let e = load_model_file(&f.to_json(), System::Furuta).unwrap_err();
        assert!(e.to_string().contains("weights") && e.to_string().contains("range"), "{e}");
        // Weights the network holds whose evaluation overflows.
        f.weights.head.bias[0] = 1e30;
        let e = load_model_file(&f.to_json(), System::Furuta).unwrap_err();
        assert!(e.to_string().contains("cannot run"), "{e}");
        let mut lab = Lab::new();
        assert!(lab.install_model_file(&f.to_json()).is_err(), "the page refuses it too");
    }

    fn regression_a_model_without_an_upright_energy_is_refused_for_control() {
        let data = delan_common::furuta_exploration(2.0, 1, 5e-4);
        let mut c = small_config(3);
        c.energy_clamp.energy_j = 0.0;
        let t = Trainer::<f64, 2>::new(&c, &data, None).unwrap();
        let e = load_model_file(&t.model_file(Default::default()).to_json(), System::Furuta).unwrap_err();
        assert_eq!(e.field, "energy_clamp", "{e}");
    }

    fn regression_training_settings_and_data_are_checked_before_training() {
        let data = delan_common::furuta_exploration(1.0, 1, 5e-4);
        let mut c = small_config(1);
        c.steps = 0;
        assert_eq!(Trainer::<f32, 2>::new(&c, &data, None).unwrap_err().field, "steps");
        let mut c = small_config(1);
        c.init.gain = 1e39;
        assert_eq!(Trainer::<f32, 2>::new(&c, &data, None).unwrap_err().field, "init.gain");
        // Within f64 but beyond what f32 training handles: the sample and column are named.
        let mut d = data.clone();
        d.samples[16].dq[0] = 1e39;
        let e = Trainer::<f32, 2>::new(&small_config(1), &d, None).unwrap_err();
        assert_eq!(e.field, "data: sample 17 column dq0", "{e}");
        assert!(Trainer::<f64, 2>::new(&small_config(1), &d, None).is_ok(), "f64 takes it");
        // The divergence guard's settings: a blow-up factor of 1 or less called every step a
        // divergence, a back-off of 0 froze the run and a negative one turned the learning rate round.
        for (blowup, backoff, field) in
            [(1.0, 0.3, "recovery.blowup_factor"), (f64::NAN, 0.3, "recovery.blowup_factor"), (20.0, 0.0, "recovery.backoff"), (20.0, -0.3, "recovery.backoff"), (20.0, 1.5, "recovery.backoff")]
        {
            let mut c = small_config(1);
            c.recovery.blowup_factor = blowup;
            c.recovery.backoff = backoff;
            assert_eq!(Trainer::<f32, 2>::new(&c, &data, None).unwrap_err().field, field, "{blowup} {backoff}");
        }
    }

    /// One bad cell in `voltage_applied` (read as NaN, the data set's rule for extra columns) became a
    /// NaN force that the force low-pass spread over every sample; the preparation now refuses it,
    /// naming the column and the sample.
    fn regression_a_bad_voltage_cell_is_named_not_spread_over_the_data() {
        let data = delan_common::furuta_exploration(1.0, 1, 5e-4);
        let motor = AnalyticModel::default_for(System::Furuta).motor();
        let mut d = data.clone();
        d.extras = vec![lab_core::dataset::ExtraColumn {
            name: lab_core::dataset::columns::VOLTAGE_APPLIED.into(),
            values: (0..d.samples.len()).map(|k| if k == 41 { f64::NAN } else { 0.5 }).collect(),
        }];
        let e = lab_core::eval::learning::training_data(&d, &motor, &Default::default()).unwrap_err();
        assert_eq!(e.column.as_deref(), Some("voltage_applied"), "{e}");
        assert!(e.to_string().contains("sample 42"), "{e}");
        let (kept, how) = lab_core::eval::learning::prepare_or_keep(&d, &motor);
        assert!(how.note().is_some_and(|n| n.contains("sample 42")), "said, not silent");
        assert!(kept.samples.iter().all(|s| s.tau.iter().all(|v| v.is_finite())), "the recorded forces kept");
    }

    fn regression_a_non_finite_loss_summary_does_not_make_the_file_unreadable() {
        let data = delan_common::furuta_exploration(2.0, 1, 5e-4);
        let t = Trainer::<f64, 2>::new(&small_config(3), &data, None).unwrap();
        let mut info = lab_core::delan::file::TrainingInfo::default();
        let mut terms = t.evaluate(false);
        terms.total = f64::NAN;
        info.final_test = Some(terms);
        let text = t.model_file(info).to_json();
        let v: serde_json::Value = serde_json::from_str(&text).unwrap();
        assert!(v["training"]["final_test"].is_null(), "the unwritable summary is left out");
        assert!(load_model_file(&text, System::Furuta).is_ok(), "and the file reads back");
    }

    fn regression_a_csv_with_a_byte_order_mark_loads() {
        let d = delan_common::furuta_exploration(0.2, 1, 0.0);
        let csv = format!("\u{feff}{}", d.to_csv());
        let back = Dataset::<2>::from_csv(&csv).unwrap();
        assert_eq!(back.len(), d.len());
    }

    fn regression_the_duplicate_header_check_is_linear_and_still_finds_duplicates() {
        // 200 000 columns: a quadratic check took minutes; this must return at once with the error.
        let mut header: Vec<String> = (0..200_000).map(|i| format!("c{i}")).collect();
        header.push("c7".into());
        let e = Dataset::<2>::from_csv(&format!("{}\n", header.join(","))).unwrap_err();
        assert!(e.to_string().contains("appears twice"), "{e}");
        assert_eq!(e.column.as_deref(), Some("c7"));
    }

    fn regression_a_seed_above_two_to_the_63_round_trips_through_the_url() {
        let s = Setup { seed: u64::MAX - 5, ..Setup::default() };
        let back = Setup::from_fragment(&s.to_fragment()).unwrap();
        assert_eq!(back.seed, u64::MAX - 5);
        let mut lab = Lab::new();
        assert!(lab.apply_setup(back).is_ok());
    }

    fn regression_session_errors_reach_the_caller_instead_of_vanishing() {
        let mut lab = Lab::new();
        let k = lab.snapshot().energy_gain;
        assert!(lab.set_energy_gain(f64::NAN).is_err(), "NaN gain is an error");
        assert_eq!(lab.snapshot().energy_gain, k, "and changes nothing");
        assert!(lab.place_pendulum(f64::INFINITY).is_err());
        assert!(lab.push(f64::NAN).is_err());
        assert!(lab.reset().is_ok() && lab.set_system(System::Cartpole).is_ok());
    }
}
