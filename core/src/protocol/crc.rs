//! CRC-16/CCITT-FALSE (a.k.a. CRC-16/IBM-3740): width 16, polynomial `0x1021`, initial value `0xFFFF`,
//! no input or output reflection, no final XOR. Check value: `crc16(b"123456789") == 0x29B1`.
//!
//! Table-driven (one 512-byte table, built at compile time), so a microcontroller can keep it in flash.
//! The polynomial detects every error of up to 3 flipped bits and every burst of up to 16 bits in frames of
//! this protocol's size (≤ 64 bytes); a random corruption beyond that passes with probability 2⁻¹⁶.

/// The generator polynomial (x¹⁶ + x¹² + x⁵ + 1, MSB-first form).
pub const POLYNOMIAL: u16 = 0x1021;
/// The register's initial value.
pub const INITIAL: u16 = 0xFFFF;

const fn build_table() -> [u16; 256] {
    let mut table = [0u16; 256];
    let mut i = 0;
    while i < 256 {
        let mut crc = (i as u16) << 8;
        let mut bit = 0;
        while bit < 8 {
            crc = if crc & 0x8000 != 0 { (crc << 1) ^ POLYNOMIAL } else { crc << 1 };
            bit += 1;
        }
        table[i] = crc;
        i += 1;
    }
    table
}

static TABLE: [u16; 256] = build_table();

/// Incremental CRC-16/CCITT-FALSE.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Crc16 {
    register: u16,
}

impl Default for Crc16 {
    fn default() -> Self {
        Self::new()
    }
}

impl Crc16 {
    /// A fresh CRC register.
    pub const fn new() -> Self {
        Self { register: INITIAL }
    }

    /// Feed bytes.
    pub fn update(&mut self, bytes: &[u8]) {
        let mut crc = self.register;
        for &b in bytes {
            crc = (crc << 8) ^ TABLE[usize::from((crc >> 8) as u8 ^ b)];
        }
        self.register = crc;
    }

    /// The CRC of everything fed so far.
    pub const fn finish(&self) -> u16 {
        self.register
    }
}

/// CRC-16/CCITT-FALSE of `bytes`.
pub fn crc16(bytes: &[u8]) -> u16 {
    let mut c = Crc16::new();
    c.update(bytes);
    c.finish()
}
