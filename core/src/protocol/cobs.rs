//! Consistent Overhead Byte Stuffing (Cheshire & Baker, 1999).
//!
//! COBS rewrites a byte string so that it contains no `0x00`, at a cost of one byte per started 254
//! bytes; a `0x00` can then delimit frames on the wire. Encoding: the output is a sequence of blocks,
//! each a code byte `c` (1–255) followed by `c − 1` non-zero data bytes; a block with `c < 255` stands
//! for its data followed by one zero, except at the very end of the frame; `c = 255` means 254 data
//! bytes with no zero after them. Both directions work on caller-provided slices (no allocation).

use core::fmt;

/// Largest encoded length of `n` input bytes (`n + ⌈n / 254⌉`, and at least 1).
pub const fn max_encoded_len(n: usize) -> usize {
    n + n / 254 + 1
}

/// Why COBS encoding or decoding failed.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum CobsError {
    /// The output slice is too small.
    OutputTooSmall,
    /// The encoded input contains a `0x00` (it must not: zero is the frame delimiter).
    ZeroInInput,
    /// A code byte announces more data bytes than the input holds.
    Truncated,
    /// The encoded input is empty (an empty frame encodes to one byte, `0x01`).
    Empty,
}

impl fmt::Display for CobsError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            Self::OutputTooSmall => "COBS: output buffer too small",
            Self::ZeroInInput => "COBS: zero byte inside an encoded frame",
            Self::Truncated => "COBS: a code byte points past the end of the frame",
            Self::Empty => "COBS: empty encoded frame",
        })
    }
}

#[cfg(feature = "std")]
impl std::error::Error for CobsError {}

/// Encode `input` into `output`; returns the encoded length (no delimiter is written).
pub fn encode(input: &[u8], output: &mut [u8]) -> Result<usize, CobsError> {
    if output.len() < max_encoded_len(input.len()) {
        return Err(CobsError::OutputTooSmall);
    }
    let mut code_at = 0; // where the current block's code byte goes
    let mut out = 1;
    let mut code: u8 = 1;
    for &b in input {
        if b == 0 {
            output[code_at] = code;
            code_at = out;
            out += 1;
            code = 1;
        } else {
            output[out] = b;
            out += 1;
            code += 1;
            if code == 0xFF {
                output[code_at] = code;
                code_at = out;
                out += 1;
                code = 1;
            }
        }
    }
    output[code_at] = code;
    Ok(out)
}

/// Decode `input` (one encoded frame without its delimiter) into `output`; returns the decoded length.
pub fn decode(input: &[u8], output: &mut [u8]) -> Result<usize, CobsError> {
    if input.is_empty() {
        return Err(CobsError::Empty);
    }
    let mut i = 0;
    let mut out = 0;
    while i < input.len() {
        let code = input[i];
        if code == 0 {
            return Err(CobsError::ZeroInInput);
        }
        i += 1;
        let n = usize::from(code) - 1;
        if i + n > input.len() {
            return Err(CobsError::Truncated);
        }
        if out + n > output.len() {
            return Err(CobsError::OutputTooSmall);
        }
        for &b in &input[i..i + n] {
            if b == 0 {
                return Err(CobsError::ZeroInInput);
            }
            output[out] = b;
            out += 1;
        }
        i += n;
        if code != 0xFF && i < input.len() {
            if out >= output.len() {
                return Err(CobsError::OutputTooSmall);
            }
            output[out] = 0;
            out += 1;
        }
    }
    Ok(out)
}
