//! The serial bridge protocol: frame layouts, decoder, bridge and host state machines, QUBE SPI mapping.
//! Runs natively and in wasm (`wasm-pack test --node core`).
use lab_core::protocol::bridge::{wrap_i24, BridgeStats, Output, Readings};
use lab_core::protocol::crc::crc16;
use lab_core::protocol::decoder::{DecodeError, DecodeResult, Decoder};
use lab_core::protocol::frame::{
    command_flags, encode_payload, features, status, Command, DeviceKind, Frame, FrameError, FrameType, Hello, Info,
    State,
};
use lab_core::protocol::host::{Fault, HostLink, HostStop, LinkConfig, LinkEvent, Phase};
use lab_core::protocol::qube::{self, CurrentCalibration, SpiCommand, SpiReply};
use lab_core::protocol::{Bridge, MAX_ENCODED_LEN, MAX_PAYLOAD_LEN, PROTOCOL_VERSION};
use lab_core::rng::Rng;

/// The handshake of the test bridge (a Furuta pendulum with tachometer, current sense and LED).
pub(crate) fn test_info() -> Info {
    let (firmware_id_len, firmware_id) = Info::make_firmware_id("test-bridge 0.1");
    Info {
        version: PROTOCOL_VERSION,
        nonce: 0,
        minor: 0,
        device: DeviceKind::Furuta,
        features: features::TACHOMETER | features::MOTOR_CURRENT | features::RGB_LED,
        counts_per_rev: [2048, 2048],
        travel_um_per_rev: 0,
        tick_hz: 500,
        watchdog_periods: 5,
        max_voltage_mv: 10_000,
        full_scale_mv: 15_000,
        firmware_id_len,
        firmware_id,
    }
}

fn decode_all(bytes: &[u8]) -> Vec<DecodeResult> {
    let mut d = Decoder::new();
    d.feed(bytes).collect()
}

fn one_frame(bytes: &[u8]) -> Frame {
    let r = decode_all(bytes);
    assert_eq!(r.len(), 1, "{r:?}");
    r[0].expect("valid frame")
}

/// A payload with a correct CRC around arbitrary header and body bytes.
fn payload_with_crc(header_and_body: &[u8]) -> Vec<u8> {
    let mut p = header_and_body.to_vec();
    let c = crc16(&p);
    p.extend_from_slice(&c.to_le_bytes());
    p
}

fn sample_state() -> State {
    State {
        seq: 7,
        t_us: 14_000,
        encoder_counts: [-3, 1024],
        tach_counts_per_s: -150,
        current_ma: 120,
        status: status::AMP_ENABLED,
        applied_seq: 6,
        rx_bad: 0,
        rx_rejected: 0,
    }
}

fn readings(enc: [i32; 2], flags: u16) -> Readings {
    Readings { encoder_counts: enc, tach_counts_per_s: 0, current_ma: 0, flags }
}

/// A bridge that has answered a Hello and sent State 0.
fn streaming_bridge() -> Bridge {
    let mut b = Bridge::new(test_info());
    assert!(matches!(b.on_frame(&Frame::Hello(Hello { nonce: 9 })), Some(Frame::Info(i)) if i.nonce == 9));
    b.begin_tick();
    let s = b.end_tick(&readings([0, 0], 0), 0, false).expect("streaming");
    assert_eq!(s.seq, 0);
    b
}

/// One tick: returns the output put on the device and the State frame.
fn tick(b: &mut Bridge, flags: u16) -> (Output, State) {
    let out = b.begin_tick();
    let s = b.end_tick(&readings([1, 2], flags), 0, false).expect("streaming");
    (out, s)
}

fn cmd(seq: u32, mv: i16, enable: bool) -> Frame {
    Frame::Command(Command::voltage(seq, mv, enable, [0, 0, 0]))
}

lab_testkit::lab_test! {
    // ---- frames and codec ----

    fn wire_bytes_match_the_documented_examples() {
        // The examples in docs/serial-protocol.md §5, computed by an independent implementation of
        // CRC-16/CCITT-FALSE and COBS written from their definitions.
        let c = Frame::Command(Command::voltage(1000, 2500, true, [0, 255, 0]));
        assert_eq!(c.encode().as_bytes(), &[0x05, 0x01, 0x11, 0xe8, 0x03, 0x01, 0x04, 0xc4, 0x09, 0x01, 0x02, 0xff, 0x03, 0x72, 0xa7, 0x00]);
        let h = Frame::Hello(Hello { nonce: 0x1234 });
        assert_eq!(h.encode().as_bytes(), &[0x07, 0x01, 0x01, 0x34, 0x12, 0x66, 0x3e, 0x00]);
        assert_eq!(Frame::Stop.encode().as_bytes(), &[0x05, 0x01, 0x03, 0x5d, 0x1e, 0x00]);
        let s = Frame::State(sample_state());
        let want: [u8; 36] = [
            0x04, 0x01, 0x10, 0x07, 0x01, 0x01, 0x03, 0xb0, 0x36, 0x01, 0x05, 0xfd, 0xff, 0xff, 0xff, 0x02, 0x04,
            0x01, 0x06, 0x6a, 0xff, 0xff, 0xff, 0x78, 0x02, 0x01, 0x02, 0x06, 0x01, 0x01, 0x01, 0x01, 0x03, 0x55,
            0x62, 0x00,
        ];
        assert_eq!(s.encode().as_bytes(), &want);
    }

    fn every_frame_type_round_trips() {
        let frames = [
            Frame::Hello(Hello { nonce: 0xBEEF }),
            Frame::Info(test_info()),
            Frame::Info(Info { firmware_id_len: 0, firmware_id: [0; 32], device: DeviceKind::Cartpole, travel_um_per_rev: 93_117, ..test_info() }),
            {
                let (n, id) = Info::make_firmware_id(&"x".repeat(40));
                Frame::Info(Info { firmware_id_len: n, firmware_id: id, ..test_info() })
            },
            Frame::Stop,
            Frame::State(sample_state()),
            Frame::State(State { encoder_counts: [(1 << 23) - 1, -(1 << 23)], seq: u32::MAX, status: u16::MAX, ..sample_state() }),
            Frame::Command(Command { seq: 3, motor: -999, flags: command_flags::DUTY | command_flags::AMP_ENABLE, led_rgb: [1, 2, 3] }),
            Frame::Command(Command::voltage(u32::MAX, i16::MIN, false, [255; 3])),
        ];
        for f in frames {
            let wire = f.encode();
            assert!(wire.len() <= lab_core::protocol::MAX_WIRE_LEN);
            assert_eq!(wire.as_bytes().iter().filter(|&&b| b == 0).count(), 1, "only the delimiter is zero");
            assert_eq!(one_frame(wire.as_bytes()), f);
        }
        let long_id = Info::make_firmware_id(&"x".repeat(40));
        assert_eq!(long_id.0, 32, "firmware id truncated to 32 bytes");
    }

    fn decoder_accepts_any_chunking() {
        let frames: Vec<Frame> = (0..20).map(|k| Frame::State(State { seq: k, ..sample_state() })).collect();
        let mut stream = Vec::new();
        for f in &frames {
            stream.extend_from_slice(f.encode().as_bytes());
        }
        let mut rng = Rng::seed_from_u64(11);
        for _ in 0..50 {
            let mut d = Decoder::new();
            let mut got = Vec::new();
            let mut at = 0;
            while at < stream.len() {
                let n = (1 + rng.below(40) as usize).min(stream.len() - at);
                got.extend(d.feed(&stream[at..at + n]).map(|r| r.unwrap()));
                at += n;
            }
            assert_eq!(got, frames);
        }
    }

    fn decoder_resynchronises_after_garbage() {
        let f = Frame::Command(Command::voltage(5, 100, true, [0; 3]));
        let mut bytes = vec![0x13, 0x37, 0xFF, 0x42];
        bytes.push(0); // end of the garbage segment
        bytes.extend_from_slice(f.encode().as_bytes());
        bytes.extend_from_slice(&[0, 0, 0]); // empty segments are skipped silently
        bytes.extend_from_slice(&f.encode().as_bytes()[..6]); // a cut frame...
        bytes.extend_from_slice(f.encode().as_bytes()); // ...merges with the next one and fails once
        bytes.extend_from_slice(f.encode().as_bytes());
        let r = decode_all(&bytes);
        assert_eq!(r.len(), 4, "{r:?}");
        assert!(r[0].is_err());
        assert_eq!(r[1], Ok(f));
        assert!(r[2].is_err());
        assert_eq!(r[3], Ok(f));
    }

    fn overflow_is_reported_once_at_the_delimiter() {
        let f = Frame::Stop;
        let mut bytes = vec![0x55; 500];
        bytes.push(0);
        bytes.extend_from_slice(f.encode().as_bytes());
        let r = decode_all(&bytes);
        assert_eq!(r, vec![Err(DecodeError::Overflow { len: 500 }), Ok(Frame::Stop)]);
        // A segment of exactly the longest encoded length is not an overflow.
        let mut edge = vec![0x55; MAX_ENCODED_LEN];
        edge.push(0);
        assert!(!matches!(decode_all(&edge)[0], Err(DecodeError::Overflow { .. })));
        let mut over = vec![0x55; MAX_ENCODED_LEN + 1];
        over.push(0);
        assert_eq!(decode_all(&over)[0], Err(DecodeError::Overflow { len: MAX_ENCODED_LEN + 1 }));
    }

    fn decoder_reports_each_kind_of_bad_frame() {
        let wire = |p: &[u8]| decode_all(encode_payload(p).as_bytes());
        // Too short.
        assert_eq!(wire(&[1, 0x10, 0]), vec![Err(DecodeError::Frame(FrameError::TooShort { len: 3 }))]);
        // Bad CRC.
        let mut p = payload_with_crc(&[1, 0x03]);
        p[3] ^= 0x01;
        assert!(matches!(wire(&p)[0], Err(DecodeError::Frame(FrameError::Crc { .. }))));
        assert!(wire(&p)[0].unwrap_err().is_crc());
        // Unknown type.
        assert_eq!(wire(&payload_with_crc(&[1, 0x7F])), vec![Err(DecodeError::Frame(FrameError::UnknownType { type_byte: 0x7F }))]);
        // Unsupported version (not Hello/Info).
        assert_eq!(wire(&payload_with_crc(&[2, 0x03])), vec![Err(DecodeError::Frame(FrameError::UnsupportedVersion { version: 2 }))]);
        // Hello and Info parse in any version (negotiation must work).
        assert!(matches!(wire(&payload_with_crc(&[9, 0x01, 1, 0]))[0], Ok(Frame::Hello(Hello { nonce: 1 }))));
        // Short body.
        assert_eq!(
            wire(&payload_with_crc(&[1, 0x11, 1, 2, 3])),
            vec![Err(DecodeError::Frame(FrameError::BadLength { frame_type: FrameType::Command, len: 3, expected: 10 }))]
        );
        // A longer body is accepted (a later minor revision appended a field), the tail ignored.
        let mut long = vec![1, 0x11, 5, 0, 0, 0, 0x10, 0x27, 1, 0, 0, 0];
        long.extend_from_slice(&[0xAA, 0xBB]);
        assert_eq!(wire(&payload_with_crc(&long))[0], Ok(Frame::Command(Command::voltage(5, 10_000, true, [0; 3]))));
        // Field errors: unknown command flag, duty beyond ±999, encoder outside 24 bits, device kind, id length.
        let bad_field = |frame: Frame, field: &str| {
            let r = decode_all(frame.encode().as_bytes());
            assert!(matches!(r[0], Err(DecodeError::Frame(FrameError::BadField { field: f, .. })) if f == field), "{field}: {r:?}");
        };
        bad_field(Frame::Command(Command { flags: 0x80, ..Command::default() }), "flags");
        bad_field(Frame::Command(Command { flags: command_flags::DUTY, motor: 1000, ..Command::default() }), "motor");
        bad_field(Frame::State(State { encoder_counts: [1 << 23, 0], ..sample_state() }), "encoder");
        bad_field(Frame::State(State { tach_counts_per_s: -(1 << 23) - 1, ..sample_state() }), "tach");
        bad_field(Frame::Info(Info { counts_per_rev: [0, 2048], ..test_info() }), "counts_per_rev");
        bad_field(Frame::Info(Info { watchdog_periods: 0, ..test_info() }), "watchdog_periods");
        // regression: a Cartpole bridge without its travel per revolution was accepted (its counts
        // would have been taken for radians).
        bad_field(Frame::Info(Info { device: DeviceKind::Cartpole, travel_um_per_rev: 0, ..test_info() }), "travel_um_per_rev");
        let mut info = vec![1, 0x02];
        info.extend_from_slice(&[0u8; 27]);
        info[2 + 3] = 3; // device kind 3
        assert!(matches!(wire(&payload_with_crc(&info))[0], Err(DecodeError::Frame(FrameError::BadField { field: "device_kind", .. }))));
        // Messages name what is wrong.
        let msg = format!("{}", DecodeError::Frame(FrameError::BadField { frame_type: FrameType::State, field: "encoder" }));
        assert!(msg.contains("State") && msg.contains("encoder"), "{msg}");
    }

    fn every_single_and_double_bit_error_is_detected() {
        // CRC-16/CCITT-FALSE has Hamming distance 4 at these lengths: every 1- and 2-bit error in the
        // payload (header, body and CRC) must be rejected. Exhaustive over a State frame (272 bits).
        let mut payload = [0u8; MAX_PAYLOAD_LEN];
        let n = Frame::State(sample_state()).write_payload(&mut payload);
        let bits = n * 8;
        let flip = |p: &mut [u8], i: usize| p[i / 8] ^= 1 << (i % 8);
        let mut checked = 0u32;
        for i in 0..bits {
            let mut p = payload;
            flip(&mut p, i);
            assert!(Frame::parse_payload(&p[..n]).is_err(), "1-bit error at {i} accepted");
            for j in i + 1..bits {
                let mut q = p;
                flip(&mut q, j);
                assert!(matches!(Frame::parse_payload(&q[..n]), Err(FrameError::Crc { .. })), "2-bit error {i},{j}");
                checked += 1;
            }
        }
        assert_eq!(checked, (bits * (bits - 1) / 2) as u32);
    }

    // ---- bridge ----

    fn bridge_is_silent_until_hello_and_sends_boot_info() {
        let mut b = Bridge::new(test_info());
        assert!(matches!(b.boot_frame(), Frame::Info(Info { nonce: 0, .. })));
        assert_eq!(b.begin_tick(), Output::SAFE);
        assert_eq!(b.end_tick(&readings([0, 0], 0), 0, false), None);
        // Commands outside a stream are rejected.
        b.on_frame(&cmd(0, 1000, true));
        assert_eq!(b.stats().rejected, 1);
        assert_eq!(b.begin_tick(), Output::SAFE);
    }

    fn command_tagged_k_is_applied_at_tick_k_plus_1() {
        let mut b = streaming_bridge();
        for k in 0..50u32 {
            // The command answering State k (distinct per k) ...
            b.on_frame(&cmd(k, (k as i16 + 1) * 30, true));
            // ... drives tick k + 1, and State k + 1 says so.
            let (out, s) = tick(&mut b, 0);
            assert_eq!(s.seq, k + 1);
            assert_eq!(s.applied_seq, k);
            assert!(s.has(status::AMP_ENABLED));
            assert!(!s.has(status::CMD_LATE) && !s.has(status::CMD_MISSING));
            // 30 (k + 1) mV at 15 V full scale = 2 (k + 1) ‰.
            assert_eq!(out.duty, 2 * (k as i16 + 1));
            assert!(out.amp_enable);
        }
        assert_eq!(b.stats().commands_applied, 50);
    }

    fn late_command_is_applied_one_tick_later_and_flagged() {
        let mut b = streaming_bridge();
        b.on_frame(&cmd(0, 1500, true));
        tick(&mut b, 0); // State 1, command 0 applied
        // The host misses State 1's slot: no command arrives before tick 2 ...
        let (out2, s2) = tick(&mut b, 0);
        assert!(s2.has(status::CMD_MISSING));
        assert_eq!(out2.duty, 100, "previous output held");
        // ... then answers State 1 after State 2 went out: accepted as late.
        b.on_frame(&cmd(1, 3000, true));
        let (out3, s3) = tick(&mut b, 0);
        assert_eq!(s3.applied_seq, 1);
        assert!(s3.has(status::CMD_LATE));
        assert_eq!(out3.duty, 200);
        assert_eq!(b.stats().commands_late, 1);
        // A current command supersedes a late one that arrived first.
        b.on_frame(&cmd(2, 600, true)); // late (latest is 3)
        b.on_frame(&cmd(3, 900, true)); // current
        let (out4, s4) = tick(&mut b, 0);
        assert_eq!((out4.duty, s4.applied_seq), (60, 3));
        assert!(!s4.has(status::CMD_LATE));
    }

    fn stale_future_and_repeated_commands_are_rejected() {
        let mut b = streaming_bridge();
        b.on_frame(&cmd(0, 1500, true));
        tick(&mut b, 0); // State 1
        tick(&mut b, 0); // State 2
        let before = b.stats().rejected;
        b.on_frame(&cmd(0, 4000, true)); // two periods old
        b.on_frame(&cmd(3, 4000, true)); // from the future
        b.on_frame(&Frame::State(sample_state())); // wrong direction
        assert_eq!(b.stats().rejected, before + 3);
        b.on_frame(&cmd(2, 300, true));
        let (_, s3) = tick(&mut b, 0);
        assert_eq!(s3.rx_rejected, 3);
        assert_eq!(s3.applied_seq, 2);
        // The same command again (latest − 1 now, already applied) is a duplicate.
        b.on_frame(&cmd(2, 300, true));
        assert_eq!(b.stats().rejected, before + 4);
        let (_, s4) = tick(&mut b, 0);
        assert!(s4.has(status::CMD_MISSING));
    }

    fn watchdog_trips_at_the_nth_missing_tick_and_latches() {
        let mut b = streaming_bridge();
        let n = test_info().watchdog_periods as u32;
        b.on_frame(&cmd(0, 1500, true));
        let (out, _) = tick(&mut b, 0);
        assert!(out.amp_enable);
        // N − 1 ticks hold the command, the N-th applies the safe output.
        for i in 1..=n {
            let (out, s) = tick(&mut b, 0);
            assert!(s.has(status::CMD_MISSING));
            if i < n {
                assert_eq!(out.duty, 100, "held at missing tick {i}");
                assert!(!s.has(status::WATCHDOG));
            } else {
                assert!(out.is_safe(), "safe at missing tick {i}");
                assert!(s.has(status::WATCHDOG | status::SAFE_LATCH) && !s.has(status::AMP_ENABLED));
            }
        }
        assert_eq!(b.stats().watchdog_trips, 1);
        // Commands resume: still safe while latched, and the latch holds.
        let (_, s) = tick(&mut b, 0);
        b.on_frame(&cmd(s.seq, 1500, true));
        let (out, s) = tick(&mut b, 0);
        assert!(out.is_safe() && s.has(status::WATCHDOG));
        // A disarming command (amp off) clears it; then driving works again.
        b.on_frame(&cmd(s.seq, 0, false));
        let (out, s) = tick(&mut b, 0);
        assert!(out.is_safe() && !s.has(status::WATCHDOG) && !s.has(status::SAFE_LATCH));
        b.on_frame(&cmd(s.seq, 1500, true));
        let (out, _) = tick(&mut b, 0);
        assert_eq!((out.amp_enable, out.duty), (true, 100));
    }

    fn watchdog_does_not_trip_while_output_is_already_safe() {
        let mut b = streaming_bridge();
        for _ in 0..50 {
            let (out, s) = tick(&mut b, 0);
            assert!(out.is_safe());
            assert!(s.has(status::CMD_MISSING) && !s.has(status::WATCHDOG));
        }
        assert_eq!(b.stats().watchdog_trips, 0);
    }

    fn device_fault_makes_the_next_tick_safe_and_latches() {
        for fault in [status::AMP_FAULT, status::STALL, status::DEVICE_ERROR] {
            let mut b = streaming_bridge();
            b.on_frame(&cmd(0, 1500, true));
            let out = b.begin_tick();
            assert!(out.amp_enable);
            let s = b.end_tick(&readings([0, 0], fault), 0, false).unwrap();
            assert!(s.has(fault | status::SAFE_LATCH));
            // The host keeps asking to drive; the very next tick is safe anyway.
            b.on_frame(&cmd(s.seq, 1500, true));
            let (out, s) = tick(&mut b, fault);
            assert!(out.is_safe(), "fault {fault:#x}");
            // Disarming while the fault is live does not clear the latch ...
            b.on_frame(&cmd(s.seq, 0, false));
            let (_, s) = tick(&mut b, 0);
            assert!(s.has(status::SAFE_LATCH));
            // ... once the fault is gone, it does.
            b.on_frame(&cmd(s.seq, 0, false));
            let (_, s) = tick(&mut b, 0);
            assert!(!s.has(status::SAFE_LATCH), "fault {fault:#x}: {:#x}", s.status);
        }
    }

    fn stop_sends_stream_end_and_goes_idle() {
        let mut b = streaming_bridge();
        b.on_frame(&cmd(0, 1500, true));
        tick(&mut b, 0);
        b.on_frame(&Frame::Stop);
        let (out, s) = tick(&mut b, 0);
        assert!(out.is_safe());
        assert!(s.has(status::STREAM_END));
        assert!(!b.is_streaming());
        assert_eq!(b.end_tick(&readings([0, 0], 0), 0, false), None);
        // A new Hello starts a fresh stream at seq 0.
        b.on_frame(&Frame::Hello(Hello { nonce: 2 }));
        b.begin_tick();
        assert_eq!(b.end_tick(&readings([0, 0], 0), 0, false).unwrap().seq, 0);
    }

    fn millivolts_are_clamped_and_converted_to_duty() {
        // full scale 15 V, clamp 10 V: duty = round(clamp(mV) · 1000 / 15000).
        let cases: [(i16, bool, i16); 8] = [
            (5000, true, 333),    // 333.3
            (-7500, true, -500),
            (7, true, 0),         // 0.47
            (8, true, 1),         // 0.53
            (-8, true, -1),
            (20000, true, 666),   // clamped to max_duty = ⌊10 V / 15 V · 1000⌋: never above 10 V
            (-32768, true, -666),
            (5000, false, 0),     // amplifier off ⇒ zero
        ];
        for (mv, en, want) in cases {
            let mut b = streaming_bridge();
            b.on_frame(&cmd(0, mv, en));
            let (out, _) = tick(&mut b, 0);
            assert_eq!(out.duty, want, "{mv} mV");
        }
        // Duty commands pass through, limited by the same clamp.
        let mut b = streaming_bridge();
        b.on_frame(&Frame::Command(Command { seq: 0, motor: 999, flags: command_flags::DUTY | command_flags::AMP_ENABLE, led_rgb: [0; 3] }));
        assert_eq!(tick(&mut b, 0).0.duty, 666);
        assert_eq!(test_info().max_duty(), 666);
        let out = Output { duty: 333, amp_enable: true, led_rgb: [0; 3] };
        lab_testkit::assert_close("voltage", out.voltage_v(15_000), 4.995, 1e-12, 0.0);
    }

    fn bridge_keeps_24_bits_of_encoder_counts() {
        assert_eq!(wrap_i24(1 << 23), -(1 << 23));
        assert_eq!(wrap_i24(-1), -1);
        assert_eq!(wrap_i24((1 << 24) + 5), 5);
        let mut b = streaming_bridge();
        b.begin_tick();
        let s = b.end_tick(&readings([(1 << 23) + 10, -(1 << 24) - 3], 0), 0, false).unwrap();
        assert_eq!(s.encoder_counts, [-(1 << 23) + 10, -3]);
        // The frame the bridge builds always passes the receiver's range checks.
        assert_eq!(one_frame(Frame::State(s).encode().as_bytes()), Frame::State(s));
    }

    // ---- host link ----

    fn handshake_retries_hello_and_ignores_boot_info_and_stale_states() {
        let cfg = LinkConfig::default();
        let mut link = HostLink::new(cfg, 77, 0);
        assert!(matches!(link.poll(0).send, Some(Frame::Hello(Hello { nonce: 77 }))));
        assert_eq!(link.poll(1000).send, None);
        assert!(link.poll(cfg.hello_interval_us).send.is_some());
        // Stale state frames and garbage do not count against the link before Info.
        assert_eq!(link.on_frame(&Frame::State(sample_state()), 300_000), LinkEvent::Nothing);
        for _ in 0..20 {
            link.on_decode_error(&DecodeError::Overflow { len: 99 }, 300_000);
        }
        assert_eq!(link.phase(), Phase::Handshake);
        // The boot Info (nonce 0, after a DTR reset) triggers an immediate Hello.
        let info = test_info();
        assert_eq!(link.on_frame(&Frame::Info(Info { nonce: 0, ..info }), 300_000), LinkEvent::Nothing);
        assert!(link.poll(300_001).send.is_some());
        // The matching Info connects.
        assert_eq!(link.on_frame(&Frame::Info(Info { nonce: 77, ..info }), 310_000), LinkEvent::Connected(Info { nonce: 77, ..info }));
        assert_eq!(link.phase(), Phase::Streaming);
        assert_eq!(link.counters().hellos_sent, 3);
        assert_eq!(link.counters().stale_states, 1);
    }

    fn handshake_times_out_with_a_clear_message() {
        let mut link = HostLink::new(LinkConfig::default(), 1, 1_000);
        let mut t = 1_000;
        let fault = loop {
            if let Some(f) = link.poll(t).stopped {
                break f;
            }
            t += 50_000;
        };
        assert!(matches!(fault, Fault::HandshakeTimeout { bytes_seen: false, .. }), "{fault:?}");
        assert!(t - 1_000 >= LinkConfig::default().handshake_timeout_us);
        let msg = format!("{fault}");
        assert!(msg.contains("Hello") && msg.contains("nothing arrived"), "{msg}");
        assert!(link.is_stopped());
    }

    fn version_and_device_mismatches_are_refused() {
        let cfg = LinkConfig { expected_device: Some(DeviceKind::Cartpole), ..LinkConfig::default() };
        let mut link = HostLink::new(cfg, 5, 0);
        link.poll(0);
        let ev = link.on_frame(&Frame::Info(Info { nonce: 5, ..test_info() }), 10);
        assert_eq!(ev, LinkEvent::SafeStop(Fault::WrongDevice { expected: DeviceKind::Cartpole, found: DeviceKind::Furuta }));
        let mut link = HostLink::new(LinkConfig::default(), 5, 0);
        link.poll(0);
        let ev = link.on_frame(&Frame::Info(Info { nonce: 5, version: 2, ..test_info() }), 10);
        assert_eq!(ev, LinkEvent::SafeStop(Fault::IncompatibleVersion { version: 2 }));
    }

    fn sequence_gaps_count_missed_periods_and_encoders_unwrap() {
        let mut link = connected_link();
        let mut st = |seq: u32, enc0: i32| {
            let s = State { seq, encoder_counts: [wrap_i24(enc0), 0], status: 0, ..sample_state() };
            match link.on_frame(&Frame::State(s), u64::from(seq) * 2000) {
                LinkEvent::State(sample) => Some((sample.missed_before, sample.position_counts[0])),
                _ => None,
            }
        };
        assert_eq!(st(10, (1 << 23) - 100), Some((0, (1 << 23) - 100)));
        assert_eq!(st(11, (1 << 23) + 50), Some((0, (1 << 23) + 50)), "crossing +2^23 unwraps");
        assert_eq!(st(14, (1 << 23) + 60), Some((2, (1 << 23) + 60)), "two periods missed");
        assert_eq!(st(14, 0), None, "duplicate ignored");
        assert_eq!(st(13, 0), None, "out of order ignored");
        assert_eq!(st(15, -5), Some((0, (1 << 24) - 5)), "full wrap forward");
        assert_eq!(link.counters().missed_periods, 2);
        assert_eq!(link.counters().out_of_order, 2);
        assert_eq!(link.counters().states, 4);
    }

    fn decode_error_streak_stops_the_link_and_commands_become_safe() {
        let mut link = connected_link();
        let limit = link.config().decode_error_streak;
        let crc = DecodeError::Frame(FrameError::Crc { computed: 1, received: 2 });
        // Errors separated by good frames never add up to a streak.
        for k in 0..20u32 {
            for _ in 0..limit - 1 {
                assert_eq!(link.on_decode_error(&crc, 0), LinkEvent::Nothing);
            }
            link.on_frame(&Frame::State(State { seq: k, status: 0, ..sample_state() }), 0);
        }
        assert!(!link.is_stopped());
        assert_eq!(link.counters().max_error_streak, limit - 1);
        let mut last = LinkEvent::Nothing;
        for _ in 0..limit {
            last = link.on_decode_error(&crc, 0);
        }
        assert_eq!(last, LinkEvent::SafeStop(Fault::DecodeErrorStreak { count: limit, last: crc }));
        assert_eq!(link.counters().crc_errors, u64::from(20 * (limit - 1) + limit));
        // Stopped: whatever the controller asks, the command is safe.
        assert_eq!(link.command(20, 5.0, true, [0; 3]), Frame::Command(Command::safe(20, [0; 3])));
        assert_eq!(link.safe_stop_frames(), [Frame::Command(Command::safe(19, [0; 3])), Frame::Stop]);
    }

    fn state_timeout_stops_the_link() {
        let mut link = connected_link();
        let timeout = link.config().state_timeout_us;
        link.on_frame(&Frame::State(State { status: 0, ..sample_state() }), 1_000_000);
        assert_eq!(link.poll(1_000_000 + timeout - 1).stopped, None);
        assert_eq!(link.poll(1_000_000 + timeout).stopped, Some(Fault::StateTimeout { silent_us: timeout }));
    }

    fn device_status_bits_stop_the_link() {
        for (bits, want_device_fault) in [
            (status::AMP_FAULT, true),
            (status::STALL, true),
            (status::WATCHDOG | status::SAFE_LATCH, true),
            (status::DEVICE_ERROR, true),
            (status::LIMIT_POS, false),
            (status::STREAM_END, false),
            (status::CMD_MISSING | status::CMD_LATE | status::OVERRUN | status::AMP_ENABLED, false),
        ] {
            let mut link = connected_link();
            let ev = link.on_frame(&Frame::State(State { seq: 3, status: bits, ..sample_state() }), 0);
            let LinkEvent::State(sample) = ev else { panic!("{ev:?}") };
            match (bits, sample.fault) {
                (_, Some(Fault::DeviceFault { status, seq: 3 })) if want_device_fault => assert_eq!(status, bits),
                (status::LIMIT_POS, Some(Fault::LimitSwitch { .. })) => {}
                (status::STREAM_END, Some(Fault::StreamEnded)) => {}
                (_, None) if bits & status::CMD_MISSING != 0 => assert!(!link.is_stopped()),
                other => panic!("status {bits:#x}: {other:?}"),
            }
        }
        let msg = format!("{}", Fault::DeviceFault { status: status::AMP_FAULT | status::SAFE_LATCH, seq: 9 });
        assert!(msg.contains("amp-fault") && msg.contains("safe-latch") && msg.contains("seq 9"), "{msg}");
    }

    fn unsolicited_info_or_disconnect_stops_the_link() {
        let mut link = connected_link();
        assert_eq!(link.on_frame(&Frame::Info(Info { nonce: 42, ..test_info() }), 0), LinkEvent::Nothing, "repeated answer");
        assert_eq!(link.on_frame(&Frame::Info(test_info()), 0), LinkEvent::SafeStop(Fault::DeviceReset));
        let mut link = connected_link();
        assert_eq!(link.on_disconnect(), LinkEvent::SafeStop(Fault::Disconnected));
        // The first reason wins.
        assert_eq!(link.stop(HostStop::Interrupted), Fault::Disconnected);
        assert!(Fault::Host(HostStop::Interrupted).is_error() && !Fault::Host(HostStop::Finished).is_error());
    }

    fn host_commands_are_clamped_and_nan_stops() {
        let mut link = connected_link();
        assert_eq!(link.command(1, 2.5, true, [1, 2, 3]), Frame::Command(Command::voltage(1, 2500, true, [1, 2, 3])));
        assert_eq!(link.command(1, -2.0004, true, [0; 3]), Frame::Command(Command::voltage(1, -2000, true, [0; 3])));
        assert_eq!(link.command(1, 50.0, true, [0; 3]), Frame::Command(Command::voltage(1, 10_000, true, [0; 3])));
        assert_eq!(link.command(1, 3.0, false, [0; 3]), Frame::Command(Command::safe(1, [0; 3])));
        assert_eq!(link.command(2, f64::NAN, true, [0; 3]), Frame::Command(Command::safe(2, [0; 3])));
        assert_eq!(link.fault(), Some(Fault::Host(HostStop::NonFiniteCommand)));
    }

    fn host_and_bridge_close_the_loop_over_bytes() {
        // The whole protocol in memory: bridge and host exchange encoded bytes every tick; a toy device
        // integrates the applied duty into encoder 0. Checks the one-tick delay end to end, then the
        // watchdog when the host goes quiet, then the host's state timeout.
        let mut bridge = Bridge::new(test_info());
        let mut link = HostLink::new(LinkConfig::default(), 321, 0);
        let (mut to_bridge, mut to_host) = (Decoder::new(), Decoder::new());
        let mut up: Vec<u8> = bridge.boot_frame().encode().as_bytes().to_vec();
        let mut down: Vec<u8> = Vec::new();
        let mut position = 0i32;
        let mut sent_mv: Vec<i16> = Vec::new(); // command answering State k, by k
        let mut applied: Vec<(u32, i16)> = Vec::new(); // (tick seq, duty) as driven
        let quiet_from = 400u32;
        let mut first_safe_after_quiet = None;
        for t in 0..600u32 {
            let now = u64::from(t) * 2000;
            // Bridge: frames received since the last tick, then the tick.
            for r in to_bridge.feed(&down).collect::<Vec<_>>() {
                match r {
                    Ok(f) => {
                        if let Some(reply) = bridge.on_frame(&f) {
                            up.extend_from_slice(reply.encode().as_bytes());
                        }
                    }
                    Err(_) => bridge.on_decode_error(),
                }
            }
            down.clear();
            let out = bridge.begin_tick();
            position += i32::from(out.duty);
            if let Some(s) = bridge.end_tick(&readings([position, 0], 0), t * 2000, false) {
                applied.push((s.seq, out.duty));
                if s.seq > quiet_from && out.is_safe() && first_safe_after_quiet.is_none() {
                    first_safe_after_quiet = Some(s);
                }
                up.extend_from_slice(Frame::State(s).encode().as_bytes());
            }
            // Host: poll, read, answer.
            if let Some(f) = link.poll(now).send {
                down.extend_from_slice(f.encode().as_bytes());
            }
            for r in to_host.feed(&up).collect::<Vec<_>>() {
                let ev = match r {
                    Ok(f) => link.on_frame(&f, now),
                    Err(e) => link.on_decode_error(&e, now),
                };
                if let LinkEvent::State(sample) = ev {
                    let k = sample.state.seq;
                    if k < quiet_from {
                        let mv = ((k % 40) as i16 - 20) * 150;
                        while sent_mv.len() <= k as usize {
                            sent_mv.push(0);
                        }
                        sent_mv[k as usize] = mv;
                        down.extend_from_slice(link.command(k, f64::from(mv) * 1e-3, true, [0; 3]).encode().as_bytes());
                    }
                }
            }
            up.clear();
        }
        assert!(matches!(link.phase(), Phase::Streaming | Phase::Stopped(_)));
        // One-tick delay: the duty driven at tick k + 1 is the host's answer to State k.
        let fs = 15_000i32;
        for &(seq, duty) in &applied {
            if seq >= 1 && seq <= quiet_from {
                let mv = i32::from(sent_mv[(seq - 1) as usize]);
                let want = (mv * 1000 + if mv >= 0 { fs / 2 } else { -fs / 2 }) / fs;
                assert_eq!(i32::from(duty), want, "tick {seq}");
            }
        }
        // Watchdog: the host's last command answered State quiet_from − 1 and drove tick quiet_from;
        // the output was held N − 1 more ticks, the N-th missing tick is safe.
        let n = u32::from(test_info().watchdog_periods);
        let s = first_safe_after_quiet.expect("watchdog made the output safe");
        assert_eq!(s.seq, quiet_from + n);
        assert!(s.has(status::WATCHDOG));
        // The host saw the watchdog bit and stopped.
        assert!(matches!(link.fault(), Some(Fault::DeviceFault { .. })), "{:?}", link.phase());
        let BridgeStats { commands_late, .. } = *bridge.stats();
        assert_eq!(commands_late, 0);
    }

    // ---- QUBE SPI mapping ----

    fn qube_motor_word_puts_enable_in_bit_15_and_duty_in_15_bits() {
        let word = |en: bool, duty: i16| SpiCommand::from_output(&Output { duty, amp_enable: en, led_rgb: [0; 3] }).motor_word();
        assert_eq!(word(true, 999), 0x8000 | 999);
        assert_eq!(word(true, -1), 0xFFFF);
        assert_eq!(word(true, -999), 0x8000 | (0x8000 - 999));
        assert_eq!(word(false, 500), 0x0000, "amplifier off ⇒ zero duty");
        for en in [false, true] {
            for duty in -999..=999i16 {
                let c = SpiCommand { mode: 1, write_mask: 7, led: [999, 0, 500], encoder_preset: [-5, 77], amp_enable: en, duty };
                let bytes = c.to_bytes();
                assert_eq!(u16::from_be_bytes([bytes[15], bytes[16]]), c.motor_word());
                assert_eq!(SpiCommand::from_bytes(&bytes), c);
            }
        }
        let b = SpiCommand::from_output(&Output { duty: 10, amp_enable: true, led_rgb: [255, 0, 128] }).to_bytes();
        assert_eq!(b[0], qube::MODE_NORMAL);
        assert_eq!(b[2], 0x1F, "motor, enable and LEDs, no encoder preset on an ordinary tick");
        assert_eq!(&b[3..9], &[0x03, 0xE7, 0, 0, 0x01, 0xF5], "LED 255 → 999, 128 → round(501.46) = 501");
        assert_eq!(b.len(), qube::SPI_FRAME_LEN);
    }

    // Byte frames from the cited public sources (docs/qube-spi-sources.md): S1 = Quanser's *QFLEX 2
    // Embedded for QUBE-Servo 2* datasheet, S2 = Quanser's Arduino QUBE-Servo 2 example and core
    // library, S4 = svanesch/interferenceQuanserQube2 `src/setup/setup.ino`.

    fn qube_reset_frame_is_the_one_quanser_sends_before_its_loop() {
        // S2 `.ino` l. 269–274, 292–294 and S4 l. 222–259: mode 1, mask 0x7F, LEDs 0, encoder presets
        // 0, motor word 0x0000 (amplifier off, which also clears a latched stall error).
        let want = [0x01, 0x00, 0x7F, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0x00, 0x00];
        assert_eq!(SpiCommand::reset().to_bytes(), want);
        assert_eq!(qube::write_mask::RESET, 0x7F);
        assert_eq!(qube::write_mask::ZERO_ENCODERS, 0x60, "S4's calibrate mask, S5 `0b01100000`");
    }

    fn qube_ordinary_tick_uses_mask_0x1f_and_the_datasheets_motor_word() {
        // S2 l. 42 and 323–324 / S4 l. 257–258: the loop's mask is 0x1F. S1 "Motor Command": 0x81F4 is
        // the amplifier on with +500 (50 % duty).
        let b = SpiCommand::from_output(&Output { duty: 500, amp_enable: true, led_rgb: [0, 0, 0] }).to_bytes();
        assert_eq!(b, [0x01, 0x00, 0x1F, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0x81, 0xF4]);
        // With the amplifier off the tick still writes the motor word, as 0x0000 (S2 l. 292–294).
        let off = SpiCommand::from_output(&Output { duty: 500, amp_enable: false, led_rgb: [0, 0, 0] }).to_bytes();
        assert_eq!((off[2], off[15], off[16]), (0x1F, 0x00, 0x00));
    }

    fn qube_led_write_puts_red_green_blue_at_bytes_3_to_8_with_their_mask_bits() {
        // S1 Table 3: bit 2 red, bit 3 green, bit 4 blue; S1 "LED Values": 0x0000–0x03E7 MSB first.
        assert_eq!(
            (qube::write_mask::LED_RED, qube::write_mask::LED_GREEN, qube::write_mask::LED_BLUE),
            (0x04, 0x08, 0x10)
        );
        let b = SpiCommand::from_output(&Output { duty: 0, amp_enable: false, led_rgb: [0, 255, 0] }).to_bytes();
        assert_eq!(&b[3..9], &[0x00, 0x00, 0x03, 0xE7, 0x00, 0x00], "full green is 999 = 0x03E7");
    }

    fn qube_tach_word_is_a_direction_bit_and_a_period_with_a_stopped_code() {
        // S1 "Tachometer Value", eq. 1: counts/s = 4 / (period · 25 ns); at rest 0x7FFFFF.
        assert_eq!(qube::tach_counts_per_s(0x7F_FFFF), 0.0, "at rest");
        assert_eq!(qube::tach_counts_per_s(0xFF_FFFF), 0.0, "at rest, the other direction bit (S6)");
        // 160 000 cycles of 25 ns = 4 ms per four counts = 1000 counts/s; bit 23 gives the sign.
        assert_eq!(qube::tach_counts_per_s(0x80_0000 | 160_000), 1000.0);
        assert_eq!(qube::tach_counts_per_s(160_000), -1000.0);
        for v in [-20_000.0, -1000.0, -25.0, 25.0, 987.0, 45_000.0] {
            let back = qube::tach_counts_per_s(qube::tach_word(v));
            assert!((back - v).abs() < 1e-3 * v.abs(), "{v} → {back}");
        }
        assert_eq!(qube::tach_word(0.0), 0x7F_FFFF);
        let mut bytes = [0u8; 17];
        bytes[0..2].copy_from_slice(&777u16.to_be_bytes());
        bytes[8..11].copy_from_slice(&(0x80_0000u32 | 160_000).to_be_bytes()[1..4]);
        let r = SpiReply::from_bytes(&bytes).to_readings(&CurrentCalibration::default());
        assert_eq!(r.tach_counts_per_s, 1000);
    }

    fn qube_current_sense_defaults_to_the_datasheets_scale() {
        // S1 eq. 2: current = (raw − 8190) / 9828 A.
        let mut bytes = [0u8; 17];
        bytes[0..2].copy_from_slice(&777u16.to_be_bytes());
        bytes[12..14].copy_from_slice(&(8190u16 + 9828).to_be_bytes());
        let r = SpiReply::from_bytes(&bytes).to_readings(&CurrentCalibration::default());
        assert_eq!(r.current_ma, 1000, "one ampere");
    }

    fn qube_reply_sign_extends_24_bit_fields_and_maps_faults() {
        let mut bytes = [0u8; 17];
        bytes[0..2].copy_from_slice(&777u16.to_be_bytes());
        bytes[2..5].copy_from_slice(&[0xFF, 0xFF, 0xFF]); // −1
        bytes[5..8].copy_from_slice(&[0x80, 0x00, 0x00]); // −2^23
        bytes[8..11].copy_from_slice(&[0x7F, 0xFF, 0xFF]); // the tachometer's "stopped"
        bytes[11] = qube::qube_status::STALL_ERROR | qube::qube_status::STALL_DETECTED;
        bytes[12..14].copy_from_slice(&[0x01, 0x2C]); // 300
        let r = SpiReply::from_bytes(&bytes);
        assert_eq!(r.module_id, 777);
        assert_eq!(r.encoder_counts, [-1, -(1 << 23)]);
        assert_eq!(r.tach, 0x7F_FFFF);
        assert_eq!(r.to_bytes()[..14], bytes[..14]);
        let cal = CurrentCalibration { zero_raw: 100, ma_num: 5, ma_den: 2 };
        let rd = r.to_readings(&cal);
        assert_eq!(rd.current_ma, 500);
        assert_eq!(rd.flags, status::STALL);
        assert_eq!(rd.tach_counts_per_s, 0);
        // The stall-detected warning alone is not a fault.
        let warn = SpiReply { status: qube::qube_status::STALL_DETECTED, ..r };
        assert_eq!(warn.to_readings(&cal).flags, 0);
        let wrong = SpiReply { module_id: 0xFFFF, status: qube::qube_status::AMP_FAULT, ..r };
        assert_eq!(wrong.to_readings(&cal).flags, status::DEVICE_ERROR | status::AMP_FAULT);
        // Round trip of random replies.
        let mut rng = Rng::seed_from_u64(5);
        for _ in 0..1000 {
            let r = SpiReply {
                module_id: rng.next_u64() as u16,
                encoder_counts: [wrap_i24(rng.next_u64() as i32), wrap_i24(rng.next_u64() as i32)],
                tach: (rng.next_u64() as u32) & 0xFF_FFFF,
                status: rng.next_u64() as u8,
                current_raw: rng.next_u64() as u16,
            };
            assert_eq!(SpiReply::from_bytes(&r.to_bytes()), r);
        }
    }
}

fn connected_link() -> HostLink {
    let mut link = HostLink::new(LinkConfig::default(), 42, 0);
    link.poll(0);
    let ev = link.on_frame(&Frame::Info(Info { nonce: 42, ..test_info() }), 0);
    assert!(matches!(ev, LinkEvent::Connected(_)));
    link
}
