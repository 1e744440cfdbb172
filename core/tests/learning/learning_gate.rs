//! The learning loop's claims on small seeded data: the quality gate (`delan::gate`) accepts a
//! right model and rejects one whose kinetic energy is scaled, measuring the scale it was given;
//! training recovers from a forced divergence (and the same run without the guard does not); the
//! lab's defaults (`eval::learning`) learn a model the gate accepts that swings both systems up.

use lab_core::collect::{collect, ExplorationConfig};
use lab_core::control::ControlGains;
use lab_core::dataset::{Dataset, Sample};
use lab_core::delan::config::RecoveryConfig;
use lab_core::delan::gate::{self, GateThresholds, Verdict};
use lab_core::delan::train::{Serial, Trainer};
use lab_core::eval::learning::{self, LearnSettings, LearnStage, Learner};
use lab_core::eval::trials::{feedback_settings, run_trials, TrialConfig};
use lab_core::model::{ConfigTerms, LagrangianModel};
use lab_core::sim::PlantConfig;
use lab_core::systems::System;

/// A model whose kinetic energy is `factor` times `inner`'s (its potential and friction unchanged).
struct ScaledKinetic<M> {
    inner: M,
    factor: f64,
}

impl<M: LagrangianModel<2>> LagrangianModel<2> for ScaledKinetic<M> {
    fn config_terms(&self, q: &[f64; 2]) -> ConfigTerms<2> {
        let mut t = self.inner.config_terms(q);
        for row in t.mass.iter_mut() {
            for v in row.iter_mut() {
                *v *= self.factor;
            }
        }
        for d in t.mass_dq.iter_mut() {
            for row in d.iter_mut() {
                for v in row.iter_mut() {
                    *v *= self.factor;
                }
            }
        }
        t
    }
    fn friction(&self, q: &[f64; 2], dq: &[f64; 2]) -> [f64; 2] {
        self.inner.friction(q, dq)
    }
}

fn exploration(system: System, seconds: f64, seed: u64) -> (PlantConfig, Dataset<2>) {
    let plant = PlantConfig::ideal(system);
    let raw = collect(&plant, ExplorationConfig { duration_s: seconds, seed, ..ExplorationConfig::for_system(system) })
        .expect("exploration");
    let data = learning::training_data(&raw, &plant.model.motor(), &Default::default()).expect("preparation");
    (plant, data)
}

fn samples(d: &Dataset<2>) -> &[Sample<2>] {
    &d.samples
}

#[test]
fn gate_accepts_the_analytic_model_and_rejects_it_with_its_kinetic_energy_scaled_4_percent() {
    for system in [System::Furuta, System::Cartpole] {
        let (plant, data) = exploration(system, 10.0, 3);
        let truth = plant.model;
        let good = gate::assess(&truth, samples(&data), &GateThresholds::default());
        assert_eq!(good.verdict, Verdict::Ready, "{system:?}: {}", good.message);
        assert!((good.energy_ratio - 1.0).abs() < 2e-3, "{system:?}: ratio {}", good.energy_ratio);

        let scaled = ScaledKinetic { inner: truth, factor: 1.04 };
        let bad = gate::assess(&scaled, samples(&data), &GateThresholds::default());
        assert_eq!(bad.verdict, Verdict::EnergyScaleOff, "{system:?}: {}", bad.message);
        // The gate measures the scale it was given (independent truth: the factor itself).
        assert!((bad.energy_ratio - 1.04).abs() < 3e-3, "{system:?}: ratio {}", bad.energy_ratio);
        assert!(bad.message.starts_with("energy scale off by +"), "{system:?}: {}", bad.message);
        let low =
            gate::assess(&ScaledKinetic { inner: truth, factor: 0.97 }, samples(&data), &GateThresholds::default());
        assert_eq!(low.verdict, Verdict::EnergyScaleOff);
        assert!((low.energy_ratio - 0.97).abs() < 3e-3, "{system:?}: ratio {}", low.energy_ratio);
    }
}

#[test]
fn gate_refuses_to_judge_on_too_little_data() {
    let (plant, data) = exploration(System::Furuta, 2.0, 1);
    let few = &data.samples[..100];
    let r = gate::assess(&plant.model, few, &GateThresholds::default());
    assert_eq!(r.verdict, Verdict::NotEnoughData);
    assert!(!r.is_ready());
}

/// The lab's defaults learn a model the gate accepts, and it swings the system up; the gate also
/// rejects that learned model with its kinetic energy scaled by 4 %.
fn learned_model_passes_the_gate_and_swings_up(system: System, seed: u64) {
    let plant = PlantConfig::ideal(system);
    let settings = LearnSettings { record_s: 60.0, seed, ..LearnSettings::default() };
    let mut l = Learner::new(&plant, settings).expect("learner");
    let mut exec = Serial { shards: 1 };
    let mut last_fraction = 0.0;
    let report = loop {
        let p = l.step(20_000, 250, &mut exec).expect("step");
        assert!(p.fraction >= last_fraction, "progress goes forward");
        last_fraction = p.fraction;
        if p.stage == LearnStage::Done {
            break p.gate.expect("a verdict at the end");
        }
    };
    assert!(report.is_ready(), "{system:?} seed {seed}: {}", report.message);
    let steps = l.trainer().unwrap().steps_done();
    assert!(steps <= learning::DEFAULT_STEPS, "{steps}");
    let model = l.model().unwrap();
    let scaled = ScaledKinetic { inner: &model, factor: 1.04 };
    let rejected = gate::assess(&scaled, l.held_out_samples(), &GateThresholds::default());
    assert_eq!(rejected.verdict, Verdict::EnergyScaleOff, "{}", rejected.message);

    let mut gains = ControlGains::for_system(system);
    gains.safety = lab_core::control::safety::SafetyConfig::for_model(&plant.model);
    gains.feedback = feedback_settings(&plant);
    let tc = TrialConfig { trials: 4, seed, ..TrialConfig::for_system(system) };
    let s = run_trials(&plant, &model, &gains, &tc).expect("trials");
    assert!(s.success_rate >= 0.75, "{system:?} seed {seed}: swing-up {}", s.success_rate);
}

#[test]
fn learned_furuta_model_passes_the_gate_and_swings_up() {
    learned_model_passes_the_gate_and_swings_up(System::Furuta, 21);
}

#[test]
fn learned_cartpole_model_passes_the_gate_and_swings_up() {
    learned_model_passes_the_gate_and_swings_up(System::Cartpole, 21);
}

fn trainer_on(data: &Dataset<2>, recovery: RecoveryConfig) -> Trainer<f32, 2> {
    let mut c =
        learning::train_config(System::Furuta, PlantConfig::ideal(System::Furuta).model.upright_energy_j(), 600, 5);
    c.batch_size = 128;
    c.architecture.hidden = vec![32, 32];
    c.recovery = recovery;
    Trainer::new(&c, data, None).expect("trainer")
}

#[test]
fn training_recovers_from_a_forced_divergence() {
    let (_, data) = exploration(System::Furuta, 10.0, 2);
    let mut exec = Serial { shards: 1 };
    let run = |recovery: RecoveryConfig| {
        let mut t = trainer_on(&data, recovery);
        t.run(300, &mut exec.clone());
        let before = t.evaluate(true).total;
        // Force a divergence: an absurd learning rate.
        t.set_learning_rate(50.0).unwrap();
        let p = t.run(300, &mut exec.clone());
        let after = t.evaluate(true).total;
        (before, after, p, t.params_finite())
    };
    let (before, after, p, finite) = run(RecoveryConfig::default());
    assert!(p.recoveries >= 1, "the divergence was detected: {p:?}");
    assert!(!p.diverged, "and recovered from: {p:?}");
    assert!(finite);
    assert!(after.is_finite() && after < 1.5 * before, "held-out loss {before} before, {after} after the recovery");

    // The same run without the guard is ruined (so the check above can fail).
    let (before_off, after_off, p_off, _) = run(RecoveryConfig { enabled: false, ..RecoveryConfig::default() });
    assert_eq!(p_off.recoveries, 0);
    assert!(!(after_off < 1.5 * before_off), "without recovery: {before_off} → {after_off}");
    let _ = &mut exec;
}

#[test]
fn a_run_that_keeps_diverging_gives_up_and_stops_updating() {
    let (_, data) = exploration(System::Furuta, 10.0, 2);
    let mut exec = Serial { shards: 1 };
    let mut t = trainer_on(&data, RecoveryConfig { max_recoveries: 2, backoff: 1.0, ..RecoveryConfig::default() });
    t.run(150, &mut exec);
    t.set_learning_rate(50.0).unwrap();
    let p = t.run(400, &mut exec);
    assert!(p.diverged, "{p:?}");
    assert_eq!(p.recoveries, 2);
    assert!(t.params_finite());
    // A given-up run no longer changes its weights.
    let frozen = t.net().params().to_vec();
    t.run(10, &mut exec);
    assert_eq!(t.net().params(), &frozen[..]);
}

#[test]
fn gate_accepts_the_true_model_on_realistic_data() {
    // The realistic rig's data carry stiction, quantisation and the matched low-pass: the truth
    // must still pass (its forward nMSE there is the data's floor, not a model error).
    for system in [System::Furuta, System::Cartpole] {
        let plant = PlantConfig::realistic(system);
        let raw =
            collect(&plant, ExplorationConfig { duration_s: 20.0, seed: 4, ..ExplorationConfig::for_system(system) })
                .expect("exploration");
        let data = learning::training_data(&raw, &plant.model.motor(), &Default::default()).expect("preparation");
        let r = gate::assess(&plant.model, &data.samples, &GateThresholds::default());
        assert_eq!(r.verdict, Verdict::Ready, "{system:?}: {}", r.message);
    }
}

#[test]
fn replicas_train_bit_identically_to_one_sharded_trainer() {
    let (_, data) = exploration(System::Furuta, 6.0, 8);
    let recovery = RecoveryConfig::default();
    let mut one = trainer_on(&data, recovery);
    let mut a = trainer_on(&data, recovery);
    let mut b = trainer_on(&data, recovery);
    let p = one.run(40, &mut Serial { shards: 2 });
    let mut last = None;
    for _ in 0..40 {
        // Two replicas, each computing its shard and receiving the other's, as the page's workers do.
        let n = a.replica_begin(2);
        assert_eq!(b.replica_begin(2), n);
        let (ga, sa) = a.replica_shard(0, n);
        let ga = ga.to_vec();
        let (gb, sb) = b.replica_shard(1, n);
        let gb = gb.to_vec();
        a.replica_receive(1, &gb, sb).unwrap();
        b.replica_receive(0, &ga, sa).unwrap();
        let pa = a.replica_finish(n);
        let pb = b.replica_finish(n);
        assert_eq!(pa.last, pb.last);
        last = Some(pa);
    }
    assert_eq!(a.net().params(), b.net().params(), "replicas stay identical");
    assert_eq!(a.net().params(), one.net().params(), "and equal one trainer with two shards");
    assert_eq!(last.unwrap().last, p.last);
    assert!(a.replica_receive(1, &[0.0; 3], Default::default()).is_err(), "a wrong-length gradient is an error");
}

#[test]
fn regression_a_model_file_the_gate_rejected_is_never_installed() {
    use lab_core::delan::file::{DelanFile, GateRecord, TrainingInfo};
    use lab_core::lab::{Lab, Setup};
    let (plant, data) = exploration(System::Furuta, 20.0, 2);
    let mut trainer = trainer_on(&data, RecoveryConfig::default());
    trainer.run(5, &mut Serial { shards: 1 });
    // Real verdicts of the gate (the analytic model: ready; it with 4 % more kinetic energy: energy
    // scale off; on 100 samples: not enough data, no ratio), recorded in a file of the trained network.
    let thresholds = GateThresholds::default();
    let ready = gate::assess(&plant.model, samples(&data), &thresholds);
    let scaled = ScaledKinetic { inner: plant.model, factor: 1.04 };
    let off = gate::assess(&scaled, samples(&data), &thresholds);
    let few = gate::assess(&plant.model, &data.samples[..100], &thresholds);
    assert_eq!(
        (ready.verdict, off.verdict, few.verdict),
        (Verdict::Ready, Verdict::EnergyScaleOff, Verdict::NotEnoughData)
    );
    let file = |gate: Option<&gate::GateReport>| {
        trainer.model_file(TrainingInfo { gate: gate.map(GateRecord::from), ..TrainingInfo::default() }).to_json()
    };
    let mut lab = Lab::with_setup(Setup::for_system(System::Furuta)).unwrap();
    for (report, installs) in [(None, true), (Some(&ready), true), (Some(&off), false), (Some(&few), false)] {
        let text = file(report);
        // The record survives the round trip, an unmeasured ratio included (JSON has no NaN).
        let parsed = DelanFile::from_json(&text).expect("readable").training.and_then(|t| t.gate);
        assert_eq!(parsed, report.map(GateRecord::from));
        assert_eq!(lab_core::any_model::recorded_gate(&text), parsed);
        match lab.install_model_file(&text) {
            Ok(kind) => assert!(installs, "installed a file the gate rejected: {kind:?}"),
            Err(e) => {
                let msg = e.to_string();
                assert!(!installs, "refused a file the gate did not reject: {msg}");
                let r = report.unwrap();
                assert!(
                    msg.contains("quality gate rejected") && msg.contains(r.message.trim_end_matches('.')),
                    "{msg}"
                );
            }
        }
    }
}
