//! The frames' CRC-16 (`lab_core::protocol::crc`): the published check value, the table against the
//! bitwise definition, incremental against one-shot.

use lab_core::protocol::crc::*;

/// Bit-by-bit reference (the definition, no table) to check the table against.
fn crc16_bitwise(bytes: &[u8]) -> u16 {
    let mut crc = INITIAL;
    for &b in bytes {
        crc ^= u16::from(b) << 8;
        for _ in 0..8 {
            crc = if crc & 0x8000 != 0 { (crc << 1) ^ POLYNOMIAL } else { crc << 1 };
        }
    }
    crc
}

lab_testkit::lab_test! {
    fn crc_matches_the_published_check_value() {
        // The catalogue check value of CRC-16/CCITT-FALSE (= CRC-16/IBM-3740).
        assert_eq!(crc16(b"123456789"), 0x29B1);
        assert_eq!(crc16(b""), 0xFFFF);
    }

    fn table_crc_equals_bitwise_definition() {
        let mut rng = lab_core::rng::Rng::seed_from_u64(7);
        for len in 0..80 {
            let data: [u8; 80] = core::array::from_fn(|_| rng.next_u64() as u8);
            assert_eq!(crc16(&data[..len]), crc16_bitwise(&data[..len]), "len {len}");
        }
    }

    fn incremental_crc_equals_one_shot() {
        let data = b"The quick brown fox jumps over the lazy dog";
        for split in 0..data.len() {
            let mut c = Crc16::new();
            c.update(&data[..split]);
            c.update(&data[split..]);
            assert_eq!(c.finish(), crc16(data));
        }
    }
}
