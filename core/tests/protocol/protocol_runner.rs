//! The bridge firmware's runner (`lab_core::protocol::runner`): bytes in, the QUBE's SPI frame out and
//! back, State frames out — the logic `firmware/qube-bridge` and `lab-native emulate` both run.
//! Runs natively and in wasm.
use lab_core::protocol::bridge::{Output, Readings};
use lab_core::protocol::frame::{features, status, Command, DeviceKind, Frame, Hello, Info};
use lab_core::protocol::qube::{self, SpiCommand, SpiReply, SPI_FRAME_LEN};
use lab_core::protocol::{Decoder, PlainDevice, QubeSpi, Runner, RunnerEvent, RunnerHooks, PROTOCOL_VERSION, TICK_HZ};

fn qube_info() -> Info {
    let (firmware_id_len, firmware_id) = Info::make_firmware_id("runner-test");
    Info {
        version: PROTOCOL_VERSION,
        nonce: 0,
        minor: 0,
        device: DeviceKind::Furuta,
        features: features::TACHOMETER | features::MOTOR_CURRENT | features::RGB_LED,
        counts_per_rev: [2048, 2048],
        travel_um_per_rev: 0,
        tick_hz: TICK_HZ,
        watchdog_periods: 5,
        max_voltage_mv: 10_000,
        full_scale_mv: 24_000,
        firmware_id_len,
        firmware_id,
    }
}

/// Records what the runner reports and the bytes it asks to send; withholds commands when told.
#[derive(Default)]
struct Recorder {
    sent: Vec<u8>,
    handled: Vec<(Frame, bool, bool)>,
    withheld: usize,
    undecodable: usize,
    withhold_commands: bool,
}

impl RunnerHooks for Recorder {
    type Error = core::convert::Infallible;
    fn admit(&mut self, frame: &Frame) -> bool {
        !(self.withhold_commands && matches!(frame, Frame::Command(_)))
    }
    fn event(&mut self, event: RunnerEvent<'_>) -> Result<(), Self::Error> {
        match event {
            RunnerEvent::Handled { frame, accepted, stream_started, reply } => {
                self.handled.push((*frame, accepted, stream_started));
                if let Some(r) = reply {
                    self.sent.extend_from_slice(r.as_bytes());
                }
            }
            RunnerEvent::Withheld(_) => self.withheld += 1,
            RunnerEvent::Undecodable(_) => self.undecodable += 1,
        }
        Ok(())
    }
}

/// What a QUBE at rest clocks back: its id, the given counts, the tach's "stopped" word, `status`.
fn qube_reply(counts: [i32; 2], status_byte: u8) -> [u8; SPI_FRAME_LEN] {
    SpiReply {
        module_id: qube::MODULE_ID_QUBE_SERVO_2,
        encoder_counts: counts,
        tach: 0x7F_FFFF,
        status: status_byte,
        current_raw: 8190,
    }
    .to_bytes()
}

fn hello_bytes(nonce: u16) -> Vec<u8> {
    Frame::Hello(Hello { nonce }).encode().as_bytes().to_vec()
}

fn command_bytes(seq: u32, mv: i16, enable: bool) -> Vec<u8> {
    Frame::Command(Command::voltage(seq, mv, enable, [255, 0, 0])).encode().as_bytes().to_vec()
}

/// Feed `bytes` one at a time (the USB task may deliver any chunking).
fn feed_bytewise(r: &mut Runner<QubeSpi>, bytes: &[u8], hooks: &mut Recorder) {
    for b in bytes {
        r.feed(core::slice::from_ref(b), hooks).unwrap();
    }
}

/// Decode everything a runner sent.
fn frames(bytes: &[u8]) -> Vec<Frame> {
    Decoder::new().feed(bytes).map(|r| r.expect("the runner sends valid frames")).collect()
}

lab_testkit::lab_test! {
    fn the_first_qube_exchange_is_quanser_s_reset_frame_and_the_rest_are_ordinary_ticks() {
        let mut r = Runner::new(qube_info(), QubeSpi::default());
        // Boot: a delimiter, then the unsolicited Info.
        let boot = r.boot_bytes();
        assert_eq!(boot.as_bytes()[0], 0);
        assert!(matches!(frames(&boot.as_bytes()[1..])[..], [Frame::Info(i)] if i.nonce == 0));
        let first = SpiCommand::from_bytes(&r.begin_tick());
        assert_eq!((first.write_mask, first.motor_word(), first.encoder_preset), (qube::write_mask::RESET, 0, [0, 0]));
        assert!(r.end_tick(&qube_reply([0, 0], 0), 0, false).is_none(), "no State before a Hello");
        for _ in 0..3 {
            let tick = SpiCommand::from_bytes(&r.begin_tick());
            assert_eq!((tick.write_mask, tick.motor_word()), (qube::write_mask::TICK, 0));
            assert!(r.end_tick(&qube_reply([0, 0], 0), 0, false).is_none());
        }
    }

    fn a_command_reaches_the_motor_word_one_tick_after_its_state_frame() {
        let mut r = Runner::new(qube_info(), QubeSpi::default());
        let mut hooks = Recorder::default();
        r.begin_tick();
        r.end_tick(&qube_reply([0, 0], 0), 0, false);
        feed_bytewise(&mut r, &hello_bytes(42), &mut hooks);
        assert!(matches!(hooks.handled[..], [(Frame::Hello(_), true, true)]), "{:?}", hooks.handled);
        assert!(matches!(frames(&hooks.sent)[..], [Frame::Info(i)] if i.nonce == 42));
        // State 0 carries the QUBE's counts.
        r.begin_tick();
        let (s0, wire) = r.end_tick(&qube_reply([-5, 1024], 0), 2000, false).expect("streaming");
        assert_eq!((s0.seq, s0.encoder_counts), (0, [-5, 1024]));
        assert!(matches!(frames(wire.as_bytes())[..], [Frame::State(s)] if s == s0));
        // 6 V answers State 0: at 24 V full scale that is duty 250 ‰, amplifier on, red LED 999.
        feed_bytewise(&mut r, &command_bytes(0, 6000, true), &mut hooks);
        let spi = SpiCommand::from_bytes(&r.begin_tick());
        assert_eq!((spi.write_mask, spi.amp_enable, spi.duty, spi.led), (qube::write_mask::TICK, true, 250, [999, 0, 0]));
        assert_eq!(spi.motor_word(), 0x8000 | 250);
        let (s1, _) = r.end_tick(&qube_reply([0, 0], 0), 4000, false).unwrap();
        assert_eq!((s1.applied_seq, s1.status & status::AMP_ENABLED), (0, status::AMP_ENABLED));
    }

    fn the_watchdog_zeroes_the_motor_word_when_commands_stop() {
        let mut r = Runner::new(qube_info(), QubeSpi::default());
        let mut hooks = Recorder::default();
        r.begin_tick();
        r.end_tick(&qube_reply([0, 0], 0), 0, false);
        r.feed(&hello_bytes(1), &mut hooks).unwrap();
        r.begin_tick();
        let (s, _) = r.end_tick(&qube_reply([0, 0], 0), 0, false).unwrap();
        r.feed(&command_bytes(s.seq, 3000, true), &mut hooks).unwrap();
        let mut words = Vec::new();
        for _ in 0..8 {
            words.push(SpiCommand::from_bytes(&r.begin_tick()).motor_word());
            r.end_tick(&qube_reply([0, 0], 0), 0, false);
        }
        // Applied, held for 4 missing ticks, then the 5th missing tick (watchdog_periods) goes safe.
        let on = 0x8000 | 125;
        assert_eq!(words, [on, on, on, on, on, 0, 0, 0]);
        assert_ne!(r.bridge().latched() & status::WATCHDOG, 0);
    }

    fn a_stall_error_makes_the_output_safe_and_the_next_stream_starts_with_a_reset_frame() {
        let mut r = Runner::new(qube_info(), QubeSpi::default());
        let mut hooks = Recorder::default();
        r.begin_tick();
        r.end_tick(&qube_reply([0, 0], 0), 0, false);
        r.feed(&hello_bytes(1), &mut hooks).unwrap();
        r.begin_tick();
        let (s, _) = r.end_tick(&qube_reply([0, 0], 0), 0, false).unwrap();
        r.feed(&command_bytes(s.seq, 3000, true), &mut hooks).unwrap();
        r.begin_tick();
        // The stall-detected warning alone does not stop anything …
        let (s, _) = r.end_tick(&qube_reply([0, 0], qube::qube_status::STALL_DETECTED), 0, false).unwrap();
        assert_eq!(s.status & status::STALL, 0);
        r.feed(&command_bytes(s.seq, 3000, true), &mut hooks).unwrap();
        assert!(SpiCommand::from_bytes(&r.begin_tick()).amp_enable);
        // … the latched stall error does: the next tick's motor word is 0 whatever the host asks.
        let err = qube::qube_status::STALL_DETECTED | qube::qube_status::STALL_ERROR;
        let (s, _) = r.end_tick(&qube_reply([0, 0], err), 0, false).unwrap();
        assert_ne!(s.status & status::STALL, 0);
        assert_ne!(s.status & status::SAFE_LATCH, 0);
        r.feed(&command_bytes(s.seq, 3000, true), &mut hooks).unwrap();
        assert_eq!(SpiCommand::from_bytes(&r.begin_tick()).motor_word(), 0);
        r.end_tick(&qube_reply([0, 0], err), 0, false);
        // The host stops (safe command, Stop) and starts again: the first tick of the new stream clears
        // the QUBE's error.
        r.feed(Frame::Stop.encode().as_bytes(), &mut hooks).unwrap();
        assert_eq!(SpiCommand::from_bytes(&r.begin_tick()).motor_word(), 0);
        let (s, _) = r.end_tick(&qube_reply([0, 0], err), 0, false).unwrap();
        assert_ne!(s.status & status::STREAM_END, 0);
        r.feed(&hello_bytes(2), &mut hooks).unwrap();
        assert!(r.codec().reset_pending());
        let reset = SpiCommand::from_bytes(&r.begin_tick());
        assert_eq!((reset.write_mask, reset.motor_word()), (qube::write_mask::RESET, 0));
        r.end_tick(&qube_reply([0, 0], 0), 0, false);
        assert_eq!(SpiCommand::from_bytes(&r.begin_tick()).write_mask, qube::write_mask::TICK);
    }

    fn a_qube_that_answers_late_is_initialised_when_it_first_answers() {
        let mut r = Runner::new(qube_info(), QubeSpi::default());
        let mut hooks = Recorder::default();
        r.feed(&hello_bytes(1), &mut hooks).unwrap();
        // The QUBE is off: MISO floats high (0xFF…), no module id. Every exchange stays the reset frame,
        // and the bridge reports a device error.
        for _ in 0..3 {
            assert_eq!(SpiCommand::from_bytes(&r.begin_tick()).write_mask, qube::write_mask::RESET);
            let (s, _) = r.end_tick(&[0xFF; SPI_FRAME_LEN], 0, false).unwrap();
            assert_ne!(s.status & status::DEVICE_ERROR, 0);
        }
        // It answers the next reset frame: from then on, ordinary ticks.
        assert_eq!(SpiCommand::from_bytes(&r.begin_tick()).write_mask, qube::write_mask::RESET);
        r.end_tick(&qube_reply([0, 0], 0), 0, false);
        assert_eq!(SpiCommand::from_bytes(&r.begin_tick()).write_mask, qube::write_mask::TICK);
    }

    fn a_new_stream_without_a_stall_error_keeps_the_encoders() {
        let mut r = Runner::new(qube_info(), QubeSpi::default());
        let mut hooks = Recorder::default();
        r.begin_tick();
        r.end_tick(&qube_reply([0, 0], 0), 0, false);
        for nonce in 1..4 {
            r.feed(&hello_bytes(nonce), &mut hooks).unwrap();
            assert!(!r.codec().reset_pending());
            r.begin_tick();
            r.end_tick(&qube_reply([0, 0], 0), 0, false);
            r.feed(Frame::Stop.encode().as_bytes(), &mut hooks).unwrap();
            r.begin_tick();
            let (s, _) = r.end_tick(&qube_reply([0, 0], 0), 0, false).unwrap();
            assert_ne!(s.status & status::STREAM_END, 0);
        }
    }

    fn withheld_and_undecodable_input_is_reported_and_never_reaches_the_bridge() {
        let mut r = Runner::new(qube_info(), QubeSpi::default());
        let mut hooks = Recorder::default();
        r.feed(&hello_bytes(1), &mut hooks).unwrap();
        r.begin_tick();
        let (s, _) = r.end_tick(&qube_reply([0, 0], 0), 0, false).unwrap();
        hooks.withhold_commands = true;
        r.feed(&command_bytes(s.seq, 3000, true), &mut hooks).unwrap();
        assert_eq!(hooks.withheld, 1);
        assert!(!SpiCommand::from_bytes(&r.begin_tick()).amp_enable, "a withheld command is not applied");
        // A corrupted frame (one byte flipped) is counted as rx_bad in the next State frame.
        let mut bad = command_bytes(s.seq + 1, 3000, true);
        bad[3] ^= 0x40;
        r.end_tick(&qube_reply([0, 0], 0), 0, false);
        r.feed(&bad, &mut hooks).unwrap();
        assert_eq!(hooks.undecodable, 1);
        r.begin_tick();
        let (s, _) = r.end_tick(&qube_reply([0, 0], 0), 0, false).unwrap();
        assert_eq!(s.rx_bad, 1);
    }

    fn the_plain_codec_hands_outputs_and_readings_through() {
        let mut info = qube_info();
        info.device = DeviceKind::Cartpole;
        let mut r = Runner::new(info, PlainDevice);
        let mut hooks = Recorder::default();
        r.feed(&hello_bytes(1), &mut hooks).unwrap();
        assert_eq!(r.begin_tick(), Output::SAFE);
        let readings = Readings { encoder_counts: [7, -9], tach_counts_per_s: 0, current_ma: 12, flags: status::LIMIT_POS };
        let (s, _) = r.end_tick(&readings, 0, false).unwrap();
        assert_eq!((s.encoder_counts, s.current_ma, s.status & status::LIMIT_POS), ([7, -9], 12, status::LIMIT_POS));
    }
}
