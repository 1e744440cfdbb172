//! The training engine's contract: stepwise runs, bit-identical resume from a serialised checkpoint,
//! learning-rate changes that keep Adam's moments, AMSGrad, the split by segment, and the model
//! file (round trip in both precisions; wrong, corrupt or mismatched files give errors naming the field).

use crate::delan_common;

use lab_core::dataset::Dataset;
use lab_core::delan::config::{SplitConfig, TrainConfig};
use lab_core::delan::data::{Split, TrainSet};
use lab_core::delan::file::{self, DelanFile};
use lab_core::delan::train::{Checkpoint, Serial, Trainer};
use lab_core::model::LagrangianModel;

fn small_config(seed: u64) -> TrainConfig {
    let mut c = TrainConfig { steps: 200, seed, batch_size: 64, ..TrainConfig::default() };
    c.architecture.hidden = vec![24, 16];
    c
}

fn small_data(seed: u64) -> Dataset<2> {
    delan_common::furuta_exploration(3.0, seed, 5e-4)
}

lab_testkit::lab_test! {
    fn delan_train_checkpoint_resumes_bit_identically() {
        let data = small_data(1);
        let mut c = small_config(4);
        c.optimizer.amsgrad = true;
        let mut a = Trainer::<f32, 2>::new(&c, &data, None).unwrap();
        let mut ex = Serial { shards: 2 };
        a.run(7, &mut ex);
        let text = serde_json::to_string(&a.checkpoint()).unwrap();
        let cp: Checkpoint<f32, 2> = serde_json::from_str(&text).unwrap();
        assert_eq!(cp, a.checkpoint(), "checkpoint survives JSON exactly");
        let mut b = Trainer::<f32, 2>::from_checkpoint(&cp, &data, None).unwrap();
        // Cross an epoch boundary (the training pairs number ≈ 2100, 32 pairs per step).
        let pa = a.run(80, &mut ex);
        let pb = b.run(80, &mut ex);
        assert_eq!(pa, pb);
        assert!(pa.epoch >= 1, "an epoch boundary was crossed");
        assert_eq!(a.net().params(), b.net().params());
        assert_eq!(a.checkpoint(), b.checkpoint());
        // Resuming on other data is refused.
        let other = small_data(2);
        let e = Trainer::<f32, 2>::from_checkpoint(&cp, &other, None).unwrap_err();
        assert_eq!(e.field, "data", "{e}");
    }

    fn delan_train_learning_rate_change_keeps_adam_moments() {
        let data = small_data(3);
        let mut t = Trainer::<f64, 2>::new(&small_config(5), &data, None).unwrap();
        let mut ex = Serial { shards: 1 };
        t.run(5, &mut ex);
        let before = t.checkpoint();
        t.set_learning_rate(1e-12).unwrap();
        assert_eq!(t.checkpoint().adam, before.adam, "moments untouched by the change");
        assert_eq!(t.learning_rate(), 1e-12);
        let p0 = t.net().params().to_vec();
        t.run(1, &mut ex);
        let moved = t.net().params().iter().zip(&p0).map(|(a, b)| (a - b).abs()).fold(0.0, f64::max);
        assert!(moved < 1e-10, "a tiny rate moves the weights by at most {moved}");
        assert_eq!(t.checkpoint().adam.t, before.adam.t + 1, "the step count continues");
        // The same step at the scheduled rate moves them visibly.
        let mut u = Trainer::<f64, 2>::from_checkpoint(&before, &data, None).unwrap();
        u.run(1, &mut ex);
        let moved = u.net().params().iter().zip(&p0).map(|(a, b)| (a - b).abs()).fold(0.0, f64::max);
        assert!(moved > 1e-5, "{moved}");
        assert!(t.set_learning_rate(-1.0).is_err());
    }

    fn delan_train_adam_first_step_and_amsgrad_running_maximum() {
        use lab_core::delan::config::OptimizerConfig;
        use lab_core::delan::train::{adam_update, AdamState};
        let plain = OptimizerConfig { final_learning_rate: None, ..OptimizerConfig::default() };
        let ams = OptimizerConfig { amsgrad: true, ..plain };
        let mut a = AdamState { m: vec![0.0, 0.0], v: vec![0.0, 0.0], v_max: vec![0.0, 0.0], t: 0 };
        let mut b = AdamState { v_max: Vec::new(), ..a.clone() };
        let (mut pa, mut pb) = ([1.0, 1.0], [1.0, 1.0]);
        adam_update(&mut a, &ams, 0.1, &[10.0, -0.5], &mut pa);
        adam_update(&mut b, &plain, 0.1, &[10.0, -0.5], &mut pb);
        // Bias-corrected first step: Δθ = −lr · g / (|g| + ε) = −lr · sign(g).
        lab_testkit::assert_close("first step", pb[0], 0.9, 1e-8, 0.0);
        lab_testkit::assert_close("first step", pb[1], 1.1, 1e-8, 0.0);
        assert_eq!(pa, pb, "AMSGrad's first step is Adam's");
        for _ in 0..200 {
            adam_update(&mut a, &ams, 0.1, &[0.01, 0.01], &mut pa);
            adam_update(&mut b, &plain, 0.1, &[0.01, 0.01], &mut pb);
        }
        assert_eq!(a.v_max[0], (1.0 - ams.beta2) * 100.0, "the maximum is the first, largest second moment");
        assert!(a.v[0] < 0.9 * a.v_max[0]);
        assert!((pa[0] - 0.9).abs() < (pb[0] - 0.9).abs(), "AMSGrad takes smaller steps after the spike");
    }

    fn delan_train_split_holds_out_whole_segments() {
        let data = small_data(6);
        let cfg = SplitConfig { test_fraction: 0.3, segment_s: 0.5 };
        let s = Split::by_segment(&data, &cfg, 9);
        assert_eq!(s.test.len(), 2, "30 % of 6 segments of 0.5 s");
        let mut covered = vec![0u8; data.len()];
        for r in s.train.iter().chain(&s.test) {
            for i in r.clone() {
                covered[i] += 1;
            }
        }
        assert!(covered.iter().all(|c| *c == 1), "train and test partition the samples");
        for r in &s.test {
            let dur = data.samples[r.end - 1].t - data.samples[r.start].t;
            assert!(dur > 0.45 && dur < 0.5, "a test piece is one whole segment ({dur} s)");
        }
        assert_eq!(s, Split::by_segment(&data, &cfg, 9), "seeded");
        assert_ne!(s, Split::by_segment(&data, &cfg, 10));
        // Consecutive pairs never cross a piece boundary.
        let t = Trainer::<f32, 2>::new(&small_config(1), &data, None).unwrap();
        let set = TrainSet::new(t.net(), &data, &s.train);
        let pieces: usize = s.train.len();
        assert_eq!(set.pair_count(), set.len() - pieces);
    }

    fn delan_train_model_file_round_trips_in_both_precisions() {
        let data = small_data(7);
        let mut t = Trainer::<f32, 2>::new(&small_config(8), &data, None).unwrap();
        t.run(10, &mut Serial { shards: 1 });
        let model = t.model();
        let text = t.model_file(Default::default()).to_json();
        let back = file::load_model::<2>(&text).unwrap();
        let back64 = DelanFile::from_json(&text).unwrap().to_model::<f64, 2>().unwrap();
        let model64 = t.net().cast::<f64>();
        for q in [[0.0, 0.0], [0.4, -2.5], [-1.0, 3.0]] {
            assert_eq!(back.config_terms(&q), model.config_terms(&q), "the controllers' model bit-identical");
            assert_eq!(back.friction(&q, &[0.5, -2.0]), model.friction(&q, &[0.5, -2.0]));
            assert_eq!(back.config_terms(&q), t.net().config_terms(&q), "bit-identical to the trained network");
            assert_eq!(back64.config_terms(&q), model64.config_terms(&q), "f64 bit-identical");
        }
        assert!(text.contains("\"kind\": \"delan\""));
        let env = file::read_envelope(&text).unwrap();
        assert_eq!((env.kind.as_str(), env.dof, env.version), ("delan", 2, file::MODEL_VERSION));
    }

    fn delan_train_bad_model_files_name_the_field() {
        let data = small_data(9);
        let t = Trainer::<f32, 2>::new(&small_config(1), &data, None).unwrap();
        let good = t.model_file(Default::default());
        let err = |f: &DelanFile| file::load_model::<2>(&f.to_json()).unwrap_err();
        let mut f = good.clone();
        f.version = 99;
        let e = err(&f);
        assert_eq!(e.field, "version", "{e}");
        assert!(e.to_string().contains("99"), "{e}");
        let mut f = good.clone();
        f.kind = "sysid".into();
        assert_eq!(err(&f).field, "kind");
        let mut f = good.clone();
        f.weights.layers[1].weight[3].pop();
        let e = err(&f);
        assert_eq!(e.field, "weights.layers[1].weight[3]", "{e}");
        let mut f = good.clone();
        f.weights.head.bias.push(0.0);
        assert_eq!(err(&f).field, "weights.head.bias");
        let mut f = good.clone();
        f.architecture.hidden = vec![24, 16, 8];
        assert_eq!(err(&f).field, "weights.layers");
        let mut f = good.clone();
        f.normalisation.mass_scale = vec![1.0];
        assert_eq!(err(&f).field, "normalisation.mass_scale");
        let mut f = good.clone();
        f.normalisation.torque_scale[1] = -1.0;
        assert_eq!(err(&f).field, "normalisation.torque_scale[1]");
        let mut f = good.clone();
        f.friction.raw.viscous = vec![0.0; 3];
        assert_eq!(err(&f).field, "friction.raw.viscous");
        assert_eq!(file::load_model::<3>(&good.to_json()).unwrap_err().field, "dof");
        // Corrupt JSON: the position is reported.
        let text = good.to_json();
        let e = file::load_model::<2>(&text[..text.len() / 2]).unwrap_err();
        assert!(e.line > 1, "{e}");
        let e = file::load_model::<2>(&text.replacen("\"architecture\"", "\"architectur\"", 1)).unwrap_err();
        assert!(e.to_string().contains("architectur"), "{e}");
        let e = file::load_model::<2>("{\"format\": \"something-else\", \"version\": 1, \"kind\": \"delan\", \"dof\": 2}").unwrap_err();
        assert_eq!(e.field, "format");
    }

    fn delan_train_bad_configurations_name_the_field() {
        let data = small_data(10);
        let mut c = small_config(1);
        c.batch_size = 63;
        assert_eq!(Trainer::<f32, 2>::new(&c, &data, None).unwrap_err().field, "batch_size");
        let mut c = small_config(1);
        c.architecture.hidden = vec![16, 0];
        assert_eq!(Trainer::<f32, 2>::new(&c, &data, None).unwrap_err().field, "architecture.hidden[1]");
        let mut c = small_config(1);
        c.loss_weights.forward = -1.0;
        assert_eq!(Trainer::<f32, 2>::new(&c, &data, None).unwrap_err().field, "loss_weights.forward");
        let mut c = small_config(1);
        c.energy_clamp.q = vec![0.0; 3];
        assert_eq!(Trainer::<f32, 2>::new(&c, &data, None).unwrap_err().field, "energy_clamp.q");
        let e = serde_json::from_str::<TrainConfig>("{\"architecture\": {\"hiden\": [8]}}").unwrap_err();
        assert!(e.to_string().contains("hiden"), "{e}");
    }
}
