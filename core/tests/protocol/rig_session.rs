//! The rig's session state machine (`lab_core::rig`) against the simulated plants in simulated time,
//! without any I/O: the bridge state machine, a plant behind encoders and the host link exactly as the
//! bytes would travel over a serial port, but every tick computed in a loop. Calibration finds the
//! centre and the hanging pendulum, the swing-up balances after it, the exploration policy explores,
//! faults stop with the amplifier off.
use lab_core::control::explore::ExplorationSettings;
use lab_core::control::safety::SafetyConfig;
use lab_core::control::{ControlGains, FeedbackSettings};
use lab_core::dataset::columns;
use lab_core::model::State;
use lab_core::protocol::bridge::{Output, Readings};
use lab_core::protocol::frame::{features, DeviceKind, Frame, Hello, Info};
use lab_core::protocol::host::{LinkConfig, LinkEvent};
use lab_core::protocol::{Bridge, HostLink, DEFAULT_WATCHDOG_PERIODS, PROTOCOL_MINOR, PROTOCOL_VERSION, TICK_HZ};
use lab_core::rig::{PolicyKind, Session, SessionConfig, SessionReport, Step, StopCause};
use lab_core::sensor::Encoder;
use lab_core::sim::{Plant, PlantConfig, PlantMode, CONTROL_PERIOD_S};
use lab_core::systems::{AnalyticModel, System};

/// A simulated plant as a bridge sees it: encoder counts from power-up, the amplifier's voltage held
/// over the tick (the bridge applies the one-tick delay, so the plant's own is off), an open circuit
/// with the amplifier off.
struct PlantDevice {
    plant: Plant,
    info: Info,
    encoders: [Encoder; 2],
    origin: [i64; 2],
}

impl PlantDevice {
    fn new(system: System, mode: PlantMode, initial: State<2>, seed: u64) -> Self {
        let mut config = PlantConfig::new(system, mode);
        config.actuation_delay = false;
        let plant = Plant::new(config, initial, seed).unwrap();
        let res = config.sensor.encoder_resolution;
        let encoders = [Encoder { resolution: res[0] }, Encoder { resolution: res[1] }];
        let per_rev = |r: f64| (core::f64::consts::TAU / r).round() as u32;
        let (device, counts_per_rev, travel_um_per_rev, full_scale_mv) = match system {
            System::Furuta => (DeviceKind::Furuta, [per_rev(res[0]), per_rev(res[1])], 0, 15_000),
            System::Cartpole => {
                (DeviceKind::Cartpole, [4096, per_rev(res[1])], (4096.0 * res[0] * 1e6).round() as u32, 24_000)
            }
        };
        let max_voltage_mv = (config.model.motor().voltage_limit_v * 1000.0).round() as u16;
        let info = Info {
            version: PROTOCOL_VERSION,
            nonce: 0,
            minor: PROTOCOL_MINOR,
            device,
            features: features::EMULATED,
            counts_per_rev,
            travel_um_per_rev,
            tick_hz: TICK_HZ,
            watchdog_periods: DEFAULT_WATCHDOG_PERIODS,
            max_voltage_mv: max_voltage_mv.min(full_scale_mv),
            full_scale_mv,
            firmware_id_len: 0,
            firmware_id: [0; 32],
        };
        let origin = [encoders[0].counts(initial.q[0]), encoders[1].counts(initial.q[1])];
        Self { plant, info, encoders, origin }
    }

    /// One tick: the sensors now, then the output held over the period.
    fn transfer(&mut self, output: &Output) -> Readings {
        let s = *self.plant.state();
        let counts = |axis: usize| (self.encoders[axis].counts(s.q[axis]) - self.origin[axis]) as i32;
        let readings =
            Readings { encoder_counts: [counts(0), counts(1)], tach_counts_per_s: 0, current_ma: 0, flags: 0 };
        let drive_v = if output.amp_enable {
            output.voltage_v(self.info.full_scale_mv)
        } else {
            self.plant.motor().voltage_for_force(0.0, s.dq[0])
        };
        self.plant.step(drive_v);
        readings
    }
}

struct Run {
    steps: Vec<(Step, State<2>)>,
    report: SessionReport,
    stop: Option<StopCause>,
}

fn gains(system: System) -> ControlGains {
    let mut g = ControlGains::for_system(system);
    g.safety = SafetyConfig::for_model(&AnalyticModel::default_for(system));
    g.feedback = FeedbackSettings::for_rig(Some(50.0), CONTROL_PERIOD_S, true);
    g
}

fn simulate(
    system: System,
    mode: PlantMode,
    initial: State<2>,
    calibrate: bool,
    policy: PolicyKind,
    duration_s: f64,
    nan_at_s: Option<f64>,
) -> Run {
    let mut dev = PlantDevice::new(system, mode, initial, 3);
    let mut bridge = Bridge::new(dev.info);
    let mut link = HostLink::new(LinkConfig::default(), 7, 0);
    let reply = bridge.on_frame(&Frame::Hello(Hello { nonce: 7 })).unwrap();
    let LinkEvent::Connected(info) = link.on_frame(&reply, 0) else { panic!("no handshake") };
    let config = SessionConfig {
        system,
        info,
        period_s: CONTROL_PERIOD_S,
        calibrate,
        duration_s: Some(duration_s),
        policy,
        gains: gains(system),
        exploration: ExplorationSettings { seed: 5, ..ExplorationSettings::for_system(system) },
        nan_at_s,
    };
    let mut session = Session::new(config, Box::new(AnalyticModel::default_for(system))).unwrap();
    let mut steps = Vec::new();
    let mut stop = None;
    for k in 0..200_000u64 {
        let out = bridge.begin_tick();
        let truth = *dev.plant.state();
        let r = dev.transfer(&out);
        let t_us = k * 2000;
        let st = bridge.end_tick(&r, t_us as u32, false).unwrap();
        let LinkEvent::State(sample) = link.on_frame(&Frame::State(st), t_us) else { panic!("no sample") };
        assert!(sample.fault.is_none(), "device fault {:?}", sample.fault);
        let step = session.on_sample(&sample);
        let cmd = link.command(st.seq, step.voltage_v, step.amp_enable && step.stop.is_none(), step.led_rgb);
        let _ = bridge.on_frame(&cmd);
        let done = step.stop.clone();
        steps.push((step, truth));
        if done.is_some() {
            stop = done;
            break;
        }
    }
    Run { steps, report: session.report(), stop }
}

fn hanging() -> State<2> {
    State::new([0.0, core::f64::consts::PI], [0.0; 2])
}

lab_testkit::lab_test! {
    fn calibration_without_stops_fails_with_a_clear_message() {
        let run = simulate(System::Furuta, PlantMode::Ideal, hanging(), true, PolicyKind::SwingUp, 1.0, None);
        match run.stop {
            Some(StopCause::Calibration(m)) => {
                assert!(m.contains("--skip-calibration") && m.contains("no positive end"), "{m}")
            }
            other => panic!("{other:?}"),
        }
        let last = &run.steps.last().unwrap().0;
        assert!(!last.amp_enable && last.voltage_v == 0.0);
    }

    fn a_nan_in_the_state_stops_with_the_amplifier_off_at_once() {
        let run = simulate(System::Furuta, PlantMode::Ideal, hanging(), false, PolicyKind::SwingUp, 5.0, Some(0.5));
        assert_eq!(run.stop, Some(StopCause::NonFinite));
        let (last, _) = run.steps.last().unwrap();
        assert!(!last.amp_enable && last.voltage_v == 0.0);
        assert_eq!(last.row.unwrap().mode_code, columns::MODE_STOPPED);
        // It happened at the first period at or after 0.5 s into the run, and every period before drove.
        assert_eq!(run.steps.len(), 251);
        assert!(run.steps[..250].iter().all(|(s, _)| s.amp_enable));
        let r = run.report;
        assert!(r.calibration.is_some_and(|c| c.skipped) && (r.run_s - 0.5).abs() < 1e-9, "{r:?}");
    }

    fn bad_exploration_settings_are_refused_naming_the_field() {
        let dev = PlantDevice::new(System::Furuta, PlantMode::Ideal, hanging(), 3);
        let config = SessionConfig {
            system: System::Furuta,
            info: dev.info,
            period_s: CONTROL_PERIOD_S,
            calibrate: false,
            duration_s: None,
            policy: PolicyKind::Excite,
            gains: gains(System::Furuta),
            exploration: ExplorationSettings { voltage_noise_v: f64::NAN, ..ExplorationSettings::default() },
            nan_at_s: None,
        };
        let e = Session::new(config.clone(), Box::new(AnalyticModel::default_for(System::Furuta))).err().unwrap();
        assert_eq!(e.field, "voltage_noise_v");
        let config = SessionConfig { period_s: 0.0, exploration: ExplorationSettings::default(), ..config };
        let e = Session::new(config, Box::new(AnalyticModel::default_for(System::Furuta))).err().unwrap();
        assert_eq!(e.field, "period_s");
    }
}

#[cfg(not(target_arch = "wasm32"))]
mod native {
    //! The long runs (tens of simulated seconds on both systems) natively only.
    use super::*;
    use lab_core::rig::CalibrationSettings;

    #[test]
    fn calibration_finds_the_centre_and_the_hanging_pendulum_on_the_realistic_plants() {
        // Powered up off-centre with the pendulum swinging: the counters' zero is nowhere special.
        for (system, initial) in [
            (System::Furuta, State::new([0.6, 3.3], [0.0; 2])),
            (System::Cartpole, State::new([0.12, core::f64::consts::PI + 0.1], [0.0; 2])),
        ] {
            let run = simulate(system, PlantMode::Realistic, initial, true, PolicyKind::SwingUp, 0.5, None);
            assert_eq!(run.stop, Some(StopCause::Finished), "{system:?}");
            let cal = run.report.calibration.expect("calibrated");
            let res = PlantConfig::realistic(system).sensor.encoder_resolution;
            // Independent truth: the plant's centre (q_a = 0) and hanging (α = π) in counts from power-up.
            let want_centre = (0.0 / res[0]).round() - (initial.q[0] / res[0]).round();
            let want_hang = (core::f64::consts::PI / res[1]).round() - (initial.q[1] / res[1]).round();
            println!("{system:?}: {cal:?} (want centre {want_centre}, hanging {want_hang})");
            // The ends are found to within the stops' compliance; the centre is their midpoint.
            assert!((cal.offsets.active_zero_counts as f64 - want_centre).abs() <= 3.0, "{system:?} centre {cal:?}");
            assert!(
                (cal.offsets.pendulum_hanging_counts as f64 - want_hang).abs() <= 1.0,
                "{system:?} hanging {cal:?}"
            );
            let hard = AnalyticModel::default_for(system).active_limits().hard;
            let span = cal.span.unwrap();
            assert!((span - 2.0 * hard).abs() < 0.02 * hard, "{system:?}: span {span} vs stops ±{hard}");
            // Every recorded (calibrated) position agrees with the truth to a count and a half.
            let mut compared = 0;
            for (step, truth) in &run.steps {
                if let Some(row) = &step.row {
                    for i in 0..2 {
                        assert!(
                            (row.q[i] - truth.q[i]).abs() <= 1.5 * res[i],
                            "{system:?} axis {i}: {row:?} vs {truth:?}"
                        );
                    }
                    compared += 1;
                }
            }
            assert!(compared > 100);
            // Calibration never pushed harder than its cap.
            let cap = CalibrationSettings::for_system(system).push_limit_v;
            assert!(run.steps.iter().filter(|(s, _)| s.row.is_none()).all(|(s, _)| s.voltage_v.abs() <= cap + 1e-12));
        }
    }

    #[test]
    fn swingup_balances_both_systems_after_calibration_on_the_realistic_plants() {
        for system in System::ALL {
            let run = simulate(system, PlantMode::Realistic, hanging(), true, PolicyKind::SwingUp, 15.0, None);
            assert_eq!(run.stop, Some(StopCause::Finished));
            let r = run.report;
            println!("{system:?}: {r:?}");
            assert!(r.calibration.is_some_and(|c| !c.skipped), "{system:?}: calibrated first");
            assert!(r.balancing_at_end && r.balance_s > 3.0, "{system:?}: {r:?}");
            // Judged on the truth: upright at the end, never at the hard stop while running.
            let (_, truth) = run.steps.last().unwrap();
            assert!(lab_core::math::wrap_angle(truth.q[1]).abs() < 0.2, "{system:?}: {truth:?}");
            let hard = AnalyticModel::default_for(system).active_limits().hard;
            assert!(r.max_active_excursion < hard);
            // The phases came in order: calibration (no rows), the kick, swing-up, balance.
            let modes: Vec<f64> = run.steps.iter().filter_map(|(s, _)| s.row.map(|r| r.mode_code)).collect();
            let first = |m: f64| modes.iter().position(|x| *x == m).unwrap();
            assert!(first(columns::MODE_OPEN_LOOP) < first(columns::MODE_SWING_UP));
            assert!(first(columns::MODE_SWING_UP) < first(columns::MODE_BALANCE));
        }
    }

    #[test]
    fn excite_runs_the_exploration_policy_inside_the_walls_over_its_energy_levels() {
        for system in System::ALL {
            let run = simulate(system, PlantMode::Realistic, hanging(), false, PolicyKind::Excite, 40.0, None);
            assert_eq!(run.stop, Some(StopCause::Finished));
            let soft = AnalyticModel::default_for(system).active_limits().soft;
            let hard = AnalyticModel::default_for(system).active_limits().hard;
            let max_q = run.steps.iter().map(|(_, t)| t.q[0].abs()).fold(0.0, f64::max);
            assert!(max_q < 0.5 * (soft + hard), "{system:?}: the active joint reached {max_q}");
            let e_star = AnalyticModel::default_for(system).upright_energy_j();
            let energies: Vec<f64> = run.steps.iter().filter_map(|(s, _)| s.energy_j.map(|e| e.0 / e_star)).collect();
            let targets: Vec<f64> = run.steps.iter().filter_map(|(s, _)| s.energy_j.map(|e| e.1 / e_star)).collect();
            let spread =
                |v: &[f64]| v.iter().copied().fold(f64::INFINITY, f64::min)..=v.iter().copied().fold(0.0, f64::max);
            let (e, t) = (spread(&energies[2500..]), spread(&targets));
            println!("{system:?}: |q_a| ≤ {max_q:.3}, E/E* in {e:?}, targets {t:?}");
            // The targets are the policy's levels (the same as `collect`'s), each held for its duration.
            let levels = ExplorationSettings::for_system(system).energy_levels;
            assert!(targets.iter().all(|t| levels.iter().any(|l| (t - l).abs() < 1e-9)), "{system:?}: {t:?}");
            assert!(t.end() - t.start() > 0.4, "{system:?}: targets {t:?}");
            assert!(*e.end() > 0.9 && *e.start() < 0.4, "{system:?}: the pendulum explored E/E* in {e:?}");
            assert!(run.steps.iter().all(|(s, _)| !s.row.is_some_and(|r| r.mode_code == columns::MODE_BALANCE)));
            // Every voltage passed the safety layer.
            let limit = gains(system).safety.voltage_limit_v;
            assert!(run.steps.iter().all(|(s, _)| s.voltage_v.abs() <= limit));
        }
    }
}
