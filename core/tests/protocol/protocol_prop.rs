//! Property tests of the protocol over arbitrary bytes and frames, and the measured CRC false-accept rate.
//! Native only (proptest does not run under wasm-pack); the fixed-vector tests are in `protocol.rs`.

use lab_core::protocol::bridge::{Output, Readings, DEVICE_FAULTS};
use lab_core::protocol::decoder::{DecodeError, Decoder};
use lab_core::protocol::frame::{
    command_flags, encode_payload, features, status, Command, DeviceKind, Frame, FrameError, Hello, Info, State,
    FIRMWARE_ID_MAX, I24_MAX, I24_MIN,
};
use lab_core::protocol::host::{HostLink, LinkConfig, LinkEvent};
use lab_core::protocol::{Bridge, MAX_PAYLOAD_LEN, PROTOCOL_VERSION};
use lab_core::rng::Rng;
use proptest::prelude::*;

fn arb_info() -> impl Strategy<Value = Frame> {
    (
        (any::<u8>(), any::<u16>(), any::<u8>(), prop_oneof![Just(DeviceKind::Furuta), Just(DeviceKind::Cartpole)]),
        (any::<u16>(), 1u32.., 1u32.., any::<u32>()),
        (1u16.., 1u8.., any::<u16>(), 1u16..),
        proptest::collection::vec(0x20u8..=0x7E, 0..=FIRMWARE_ID_MAX),
    )
        .prop_map(|((version, nonce, minor, device), (feat, c0, c1, travel), (tick_hz, wd, max_mv, fs_mv), id)| {
            let mut firmware_id = [0u8; FIRMWARE_ID_MAX];
            firmware_id[..id.len()].copy_from_slice(&id);
            Frame::Info(Info {
                version,
                nonce,
                minor,
                device,
                features: feat,
                counts_per_rev: [c0, c1],
                travel_um_per_rev: travel,
                tick_hz,
                watchdog_periods: wd,
                max_voltage_mv: max_mv,
                full_scale_mv: fs_mv,
                firmware_id_len: id.len() as u8,
                firmware_id,
            })
        })
}

fn arb_state() -> impl Strategy<Value = Frame> {
    (
        (any::<u32>(), any::<u32>(), I24_MIN..=I24_MAX, I24_MIN..=I24_MAX, I24_MIN..=I24_MAX),
        (any::<i16>(), any::<u16>(), any::<u32>(), any::<u8>(), any::<u8>()),
    )
        .prop_map(|((seq, t_us, e0, e1, tach), (current_ma, st, applied_seq, rx_bad, rx_rejected))| {
            Frame::State(State {
                seq,
                t_us,
                encoder_counts: [e0, e1],
                tach_counts_per_s: tach,
                current_ma,
                status: st,
                applied_seq,
                rx_bad,
                rx_rejected,
            })
        })
}

fn arb_command() -> impl Strategy<Value = Frame> {
    (any::<u32>(), 0u8..=command_flags::ALL, any::<i16>(), -999i16..=999, any::<[u8; 3]>()).prop_map(
        |(seq, flags, mv, duty, led_rgb)| {
            let motor = if flags & command_flags::DUTY != 0 { duty } else { mv };
            Frame::Command(Command { seq, motor, flags, led_rgb })
        },
    )
}

fn arb_frame() -> impl Strategy<Value = Frame> {
    prop_oneof![
        any::<u16>().prop_map(|nonce| Frame::Hello(Hello { nonce })),
        arb_info(),
        Just(Frame::Stop),
        arb_state(),
        arb_command(),
    ]
}

/// Feed `bytes` in chunks whose sizes cycle through `chunks`.
fn feed_chunked(d: &mut Decoder, bytes: &[u8], chunks: &[usize]) -> Vec<Result<Frame, DecodeError>> {
    let mut out = Vec::new();
    let mut at = 0;
    let mut i = 0;
    while at < bytes.len() {
        let n = chunks[i % chunks.len()].clamp(1, bytes.len() - at);
        out.extend(d.feed(&bytes[at..at + n]));
        at += n;
        i += 1;
    }
    out
}

fn test_info() -> Info {
    let (firmware_id_len, firmware_id) = Info::make_firmware_id("prop");
    Info {
        version: PROTOCOL_VERSION,
        nonce: 0,
        minor: 0,
        device: DeviceKind::Furuta,
        features: features::TACHOMETER,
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

/// An input to the bridge in the state-machine property.
#[derive(Clone, Debug)]
enum BridgeOp {
    /// A command for State `latest + delta`.
    Command {
        delta: i8,
        motor: i16,
        flags: u8,
    },
    Hello,
    Stop,
    BadFrame,
    Tick {
        device_flags: u16,
    },
}

fn arb_bridge_op() -> impl Strategy<Value = BridgeOp> {
    prop_oneof![
        8 => (-3i8..=1, any::<i16>(), 0u8..=command_flags::ALL).prop_map(|(delta, motor, flags)| {
            let motor = if flags & command_flags::DUTY != 0 { motor.clamp(-999, 999) } else { motor };
            BridgeOp::Command { delta, motor, flags }
        }),
        1 => Just(BridgeOp::Hello),
        1 => Just(BridgeOp::Stop),
        1 => Just(BridgeOp::BadFrame),
        10 => prop_oneof![
            6 => Just(0u16),
            1 => Just(status::AMP_FAULT),
            1 => Just(status::STALL),
            1 => Just(status::DEVICE_ERROR),
            1 => Just(status::LIMIT_NEG),
        ].prop_map(|device_flags| BridgeOp::Tick { device_flags }),
    ]
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 512, failure_persistence: None, ..ProptestConfig::default() })]

    #[test]
    fn arbitrary_bytes_never_panic_and_yield_one_result_per_segment(
        bytes in proptest::collection::vec(prop_oneof![3 => any::<u8>(), 1 => Just(0u8)], 0..3000),
        chunks in proptest::collection::vec(1usize..80, 1..20),
    ) {
        let mut d = Decoder::new();
        let results = feed_chunked(&mut d, &bytes, &chunks);
        let segments = bytes.split(|&b| b == 0).count() - 1; // segments closed by a delimiter ...
        let empty = bytes.split(|&b| b == 0).take(segments).filter(|s| s.is_empty()).count(); // ... minus empty ones
        prop_assert_eq!(results.len(), segments - empty);
        prop_assert_eq!(d.pending(), bytes.split(|&b| b == 0).next_back().map_or(0, |s| s.len()));
        for r in results.into_iter().flatten() {
            // Whatever was accepted is a valid frame: it survives its own round trip.
            let mut d2 = Decoder::new();
            let again: Vec<_> = d2.feed(r.encode().as_bytes()).collect();
            prop_assert_eq!(again, vec![Ok(r)]);
        }
    }

    #[test]
    fn valid_frames_round_trip_through_any_chunking_and_interleaved_garbage(
        frames in proptest::collection::vec(arb_frame(), 1..25),
        garbage in proptest::collection::vec(proptest::collection::vec(any::<u8>(), 0..90), 25),
        chunks in proptest::collection::vec(1usize..100, 1..20),
    ) {
        let mut stream = Vec::new();
        for (f, g) in frames.iter().zip(&garbage) {
            stream.extend_from_slice(g);
            stream.push(0); // whatever the garbage was, the frame starts after a delimiter
            stream.extend_from_slice(f.encode().as_bytes());
        }
        let mut d = Decoder::new();
        let decoded: Vec<Frame> = feed_chunked(&mut d, &stream, &chunks).into_iter().flatten().collect();
        // Every valid frame comes out, in order (garbage may add errors, and could add a frame only
        // at the CRC's rate, so check a subsequence).
        let mut it = decoded.iter();
        for f in &frames {
            prop_assert!(it.any(|g| g == f), "frame {:?} lost", f);
        }
        // Without garbage, exactly the frames.
        let clean: Vec<u8> = frames.iter().flat_map(|f| f.encode().as_bytes().to_vec()).collect();
        let mut d = Decoder::new();
        let got: Vec<_> = feed_chunked(&mut d, &clean, &chunks);
        prop_assert_eq!(got, frames.iter().map(|f| Ok(*f)).collect::<Vec<_>>());
    }

    #[test]
    fn bridge_invariants_hold_under_arbitrary_inputs(ops in proptest::collection::vec(arb_bridge_op(), 0..600)) {
        let info = test_info();
        let max_duty = info.max_duty();
        let wd = u32::from(info.watchdog_periods);
        let mut b = Bridge::new(info);
        let mut latest: Option<u32> = None;
        let mut fault_last_tick = false;
        let mut driving_missing = 0u32;
        let mut hello_since_tick = false;
        for op in ops {
            match op {
                BridgeOp::Command { delta, motor, flags } => {
                    let seq = latest.unwrap_or(0).wrapping_add(delta as i32 as u32);
                    b.on_frame(&Frame::Command(Command { seq, motor, flags, led_rgb: [1, 2, 3] }));
                }
                BridgeOp::Hello => {
                    let reply = b.on_frame(&Frame::Hello(Hello { nonce: 3 }));
                    let answered = matches!(reply, Some(Frame::Info(Info { nonce: 3, .. })));
                    prop_assert!(answered, "Hello unanswered: {:?}", reply);
                    hello_since_tick = true;
                }
                BridgeOp::Stop => { b.on_frame(&Frame::Stop); }
                BridgeOp::BadFrame => b.on_decode_error(),
                BridgeOp::Tick { device_flags } => {
                    let latched_before = b.latched();
                    let out: Output = b.begin_tick();
                    prop_assert!(out.duty.abs() <= max_duty);
                    prop_assert!(out.amp_enable || out.duty == 0, "duty without amplifier: {:?}", out);
                    if latched_before != 0 || fault_last_tick {
                        prop_assert!(out.is_safe(), "latched {:#x} / fault last tick, yet {:?}", latched_before, out);
                    }
                    let readings = Readings { encoder_counts: [5, -5], tach_counts_per_s: 0, current_ma: 0, flags: device_flags };
                    let was_streaming = b.is_streaming();
                    let st = b.end_tick(&readings, 0, false);
                    prop_assert_eq!(st.is_some(), was_streaming);
                    if let Some(s) = st {
                        match latest {
                            Some(prev) if !(hello_since_tick && s.seq == 0) => prop_assert_eq!(s.seq, prev.wrapping_add(1)),
                            _ => prop_assert_eq!(s.seq, 0),
                        }
                        let fresh_command = !s.has(status::CMD_MISSING) && !s.has(status::STREAM_END);
                        if fresh_command && s.seq >= 1 && s.applied_seq != u32::MAX {
                            // A command was applied this tick: it answered State seq − 1, or seq − 2 if late.
                            let want = if s.has(status::CMD_LATE) { s.seq.wrapping_sub(2) } else { s.seq.wrapping_sub(1) };
                            prop_assert_eq!(s.applied_seq, want);
                        }
                        prop_assert_eq!(s.has(status::AMP_ENABLED), out.amp_enable);
                        if s.has(status::CMD_MISSING) && !out.is_safe() {
                            driving_missing += 1;
                            prop_assert!(driving_missing < wd, "drove {} ticks without a command", driving_missing);
                        } else {
                            driving_missing = 0;
                        }
                        latest = if b.is_streaming() { Some(s.seq) } else { None };
                    }
                    fault_last_tick = device_flags & DEVICE_FAULTS != 0 && was_streaming;
                    hello_since_tick = false;
                }
            }
        }
    }

    #[test]
    fn host_link_never_panics_and_stays_stopped(
        frames in proptest::collection::vec(prop_oneof![4 => arb_state(), 1 => arb_info(), 1 => arb_command()], 0..200),
        errors in proptest::collection::vec(any::<bool>(), 200),
        dts in proptest::collection::vec(0u64..30_000, 200),
    ) {
        let mut link = HostLink::new(LinkConfig::default(), 9, 0);
        let mut now = 0;
        let mut stopped = false;
        let info = Frame::Info(Info { nonce: 9, ..test_info() });
        link.poll(0);
        link.on_frame(&info, 0);
        for (i, f) in frames.iter().enumerate() {
            now += dts[i];
            let _ = link.poll(now);
            let ev = if errors[i] {
                link.on_decode_error(&DecodeError::Frame(FrameError::Crc { computed: 0, received: 1 }), now)
            } else {
                link.on_frame(f, now)
            };
            if stopped {
                prop_assert!(link.is_stopped());
                prop_assert!(!matches!(ev, LinkEvent::SafeStop(_) | LinkEvent::Connected(_)));
            }
            stopped = link.is_stopped();
            let c = link.command(i as u32, 3.0, true, [0; 3]);
            if stopped {
                prop_assert_eq!(c, Frame::Command(Command::safe(i as u32, [0; 3])));
            }
        }
    }
}

/// Payload of a typical State frame.
fn state_payload() -> ([u8; MAX_PAYLOAD_LEN], usize) {
    let s = State {
        seq: 123_456,
        t_us: 246_912_000,
        encoder_counts: [-512, 1024],
        tach_counts_per_s: 300,
        current_ma: -80,
        status: status::AMP_ENABLED,
        applied_seq: 123_455,
        rx_bad: 0,
        rx_rejected: 0,
    };
    let mut p = [0u8; MAX_PAYLOAD_LEN];
    let n = Frame::State(s).write_payload(&mut p);
    (p, n)
}

#[test]
fn random_body_and_crc_pass_the_crc_at_rate_2_pow_minus_16() {
    // Replace a State frame's body and CRC with uniform random bytes (a corruption far beyond what the
    // CRC detects with certainty) and push it through the full wire path (COBS, delimiter, decoder).
    // The CRC then matches with probability exactly 2⁻¹⁶: the count must be Binomial(N, 2⁻¹⁶).
    let trials: u64 = 1 << 23;
    let (base, n) = state_payload();
    let mut rng = Rng::seed_from_u64(2024);
    let mut d = Decoder::new();
    let (mut crc_passed, mut accepted) = (0u64, 0u64);
    for _ in 0..trials {
        let mut p = base;
        let mut i = 2;
        while i < n {
            let r = rng.next_u64().to_le_bytes();
            let k = (n - i).min(8);
            p[i..i + k].copy_from_slice(&r[..k]);
            i += k;
        }
        for r in d.feed(encode_payload(&p[..n]).as_bytes()) {
            match r {
                Err(DecodeError::Frame(FrameError::Crc { .. })) => {}
                Ok(_) => {
                    crc_passed += 1;
                    accepted += 1;
                }
                Err(_) => crc_passed += 1, // passed the CRC, then failed a field range check
            }
        }
    }
    let expected = trials as f64 / 65536.0;
    let sigma = (trials as f64 * (1.0 / 65536.0) * (1.0 - 1.0 / 65536.0)).sqrt();
    let rate = crc_passed as f64 / trials as f64;
    println!(
        "CRC false-accept: {crc_passed} of {trials} random bodies passed the CRC (rate {rate:.3e} = 2^{:.3}; \
         expected {expected:.0} ± {sigma:.1}); {accepted} also passed the field checks",
        rate.log2()
    );
    assert!((crc_passed as f64 - expected).abs() <= 5.0 * sigma, "{crc_passed} vs {expected} ± {sigma}");
    assert!(accepted <= crc_passed);
}

#[test]
fn random_wire_corruptions_are_rejected_except_at_the_crc_rate() {
    // Corrupt 1–4 random bytes of an encoded frame on the wire (any value, including new delimiters),
    // then decode; a false accept is any frame that comes out different from the original.
    let trials: u64 = 1 << 21;
    let (base, n) = state_payload();
    let wire = encode_payload(&base[..n]);
    let original = Frame::parse_payload(&base[..n]).unwrap();
    let body_len = wire.len() - 1; // keep the final delimiter
    let mut rng = Rng::seed_from_u64(99);
    let mut d = Decoder::new();
    let (mut false_accepts, mut survived_intact) = (0u64, 0u64);
    for _ in 0..trials {
        let mut w = [0u8; 80];
        w[..wire.len()].copy_from_slice(wire.as_bytes());
        let hits = 1 + rng.below(4) as usize;
        for _ in 0..hits {
            let at = rng.below(body_len as u64) as usize;
            w[at] ^= 1 + rng.below(255) as u8; // a different byte
        }
        d.reset();
        for r in d.feed(&w[..wire.len()]) {
            match r {
                Ok(f) if f == original => survived_intact += 1, // two hits on one byte cancelled out
                Ok(_) => false_accepts += 1,
                Err(_) => {}
            }
        }
    }
    let bound = trials as f64 / 65536.0 + 5.0 * (trials as f64 / 65536.0).sqrt();
    println!(
        "wire corruption: {false_accepts} false accepts in {trials} corrupted frames (rate {:.3e}; CRC rate bound \
         {bound:.0}); {survived_intact} corruptions cancelled out",
        false_accepts as f64 / trials as f64
    );
    assert!((false_accepts as f64) <= bound, "{false_accepts} false accepts");
}

#[test]
fn every_sampled_three_bit_error_is_detected() {
    // Hamming distance 4: no 3-bit error in a 34-byte payload passes (sampled: 10⁶ of the 3.3·10⁶).
    let (base, n) = state_payload();
    let bits = (n * 8) as u64;
    let mut rng = Rng::seed_from_u64(5);
    for _ in 0..1_000_000 {
        let mut p = base;
        let (i, j, k) = (rng.below(bits), rng.below(bits), rng.below(bits));
        if i == j || j == k || i == k {
            continue;
        }
        for b in [i, j, k] {
            p[(b / 8) as usize] ^= 1 << (b % 8);
        }
        assert!(matches!(Frame::parse_payload(&p[..n]), Err(FrameError::Crc { .. })), "bits {i} {j} {k}");
    }
}
