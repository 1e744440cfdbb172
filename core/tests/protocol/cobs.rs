//! COBS framing (`lab_core::protocol::cobs`): the paper's examples, long runs, random round trips,
//! malformed input.

use lab_core::protocol::cobs::*;

fn roundtrip(input: &[u8]) {
    let mut enc = [0u8; 600];
    let n = encode(input, &mut enc).unwrap();
    assert!(n <= max_encoded_len(input.len()));
    assert!(!enc[..n].contains(&0), "encoded output holds no zero");
    let mut dec = [0u8; 600];
    let m = decode(&enc[..n], &mut dec).unwrap();
    assert_eq!(&dec[..m], input);
}

lab_testkit::lab_test! {
    fn cobs_matches_the_papers_examples() {
        // Examples from Cheshire & Baker's COBS paper (and its common restatements).
        let cases: [(&[u8], &[u8]); 6] = [
            (&[0x00], &[0x01, 0x01]),
            (&[0x00, 0x00], &[0x01, 0x01, 0x01]),
            (&[0x11, 0x22, 0x00, 0x33], &[0x03, 0x11, 0x22, 0x02, 0x33]),
            (&[0x11, 0x22, 0x33, 0x44], &[0x05, 0x11, 0x22, 0x33, 0x44]),
            (&[0x11, 0x00, 0x00, 0x00], &[0x02, 0x11, 0x01, 0x01, 0x01]),
            (&[], &[0x01]),
        ];
        for (raw, want) in cases {
            let mut out = [0u8; 16];
            let n = encode(raw, &mut out).unwrap();
            assert_eq!(&out[..n], want, "encode {raw:02x?}");
            let mut back = [0u8; 16];
            let m = decode(want, &mut back).unwrap();
            assert_eq!(&back[..m], raw, "decode {want:02x?}");
        }
    }

    fn cobs_long_runs_use_0xff_blocks() {
        // 254 non-zero bytes: one full block (0xFF) plus the final empty block.
        let raw: [u8; 254] = core::array::from_fn(|i| (i % 255 + 1) as u8);
        let mut out = [0u8; 300];
        let n = encode(&raw, &mut out).unwrap();
        assert_eq!(n, 256);
        assert_eq!(out[0], 0xFF);
        assert_eq!(out[255], 0x01);
        roundtrip(&raw);
        let raw2: [u8; 255] = core::array::from_fn(|i| (i % 255 + 1) as u8);
        roundtrip(&raw2);
    }

    fn cobs_roundtrips_random_data() {
        let mut rng = lab_core::rng::Rng::seed_from_u64(3);
        for len in 0..520 {
            let data: [u8; 520] = core::array::from_fn(|_| {
                // many zeros and many long non-zero runs
                let r = rng.next_u64();
                if r % 4 == 0 { 0 } else { (r >> 8) as u8 | 1 }
            });
            roundtrip(&data[..len]);
        }
    }

    fn cobs_rejects_malformed_input() {
        let mut out = [0u8; 16];
        assert_eq!(decode(&[], &mut out), Err(CobsError::Empty));
        assert_eq!(decode(&[0x05, 0x11, 0x22], &mut out), Err(CobsError::Truncated));
        assert_eq!(decode(&[0x03, 0x11, 0x00], &mut out), Err(CobsError::ZeroInInput));
        assert_eq!(decode(&[0x00], &mut out), Err(CobsError::ZeroInInput));
        let mut tiny = [0u8; 2];
        assert_eq!(decode(&[0x04, 1, 2, 3], &mut tiny), Err(CobsError::OutputTooSmall));
        assert_eq!(encode(&[1, 2, 3], &mut tiny), Err(CobsError::OutputTooSmall));
    }
}
