//! The three number formats of C3D files: Intel (little-endian IEEE), DEC (little-endian
//! integers, VAX F-floats) and MIPS/SGI (big-endian IEEE).

/// The machine a file was written for, from byte 4 of the parameter section.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Processor {
    /// Intel x86: little-endian, IEEE floats (code 84).
    Intel,
    /// DEC VAX/Alpha: little-endian integers, VAX F floats (code 85).
    Dec,
    /// MIPS/SGI: big-endian, IEEE floats (code 86).
    Mips,
}

impl Processor {
    /// The processor with this parameter-section code.
    pub fn from_code(code: u8) -> Option<Processor> {
        match code {
            84 => Some(Processor::Intel),
            85 => Some(Processor::Dec),
            86 => Some(Processor::Mips),
            _ => None,
        }
    }

    /// The name used in `info` output.
    pub fn name(self) -> &'static str {
        match self {
            Processor::Intel => "intel",
            Processor::Dec => "dec",
            Processor::Mips => "mips",
        }
    }

    /// A 16-bit word; `b` must hold at least 2 bytes.
    #[inline(always)]
    pub fn u16(self, b: &[u8]) -> u16 {
        let w = [b[0], b[1]];
        match self {
            Processor::Mips => u16::from_be_bytes(w),
            _ => u16::from_le_bytes(w),
        }
    }

    /// A signed 16-bit word.
    #[inline(always)]
    pub fn i16(self, b: &[u8]) -> i16 {
        self.u16(b) as i16
    }

    /// A 32-bit float; `b` must hold at least 4 bytes.
    #[inline(always)]
    pub fn f32(self, b: &[u8]) -> f32 {
        let w = [b[0], b[1], b[2], b[3]];
        match self {
            Processor::Intel => f32::from_le_bytes(w),
            Processor::Mips => f32::from_be_bytes(w),
            Processor::Dec => dec_to_f32(w),
        }
    }
}

/// Converts a VAX F float (as stored: two little-endian 16-bit words, the high word
/// first) to IEEE. VAX F has the IEEE single layout once the words are swapped, but its
/// exponent bias is 128 with the binary point before the hidden bit, i.e. it is 4 times
/// the IEEE value of the same bits. There are no infinities or NaNs, and exponent 0
/// means zero.
#[inline(always)]
pub fn dec_to_f32(b: [u8; 4]) -> f32 {
    let bits = u32::from_le_bytes([b[2], b[3], b[0], b[1]]);
    let exponent = (bits >> 23) & 0xff;
    if exponent > 2 {
        // Dividing by 4 is subtracting 2 from the exponent: exact.
        f32::from_bits(bits - (2 << 23))
    } else if exponent == 0 {
        0.0
    } else {
        // The result is subnormal in IEEE: compute it instead of shifting bits.
        let sign = if bits >> 31 == 1 { -1.0 } else { 1.0 };
        let mantissa = 1.0 + (bits & 0x7f_ffff) as f64 / (1u32 << 23) as f64;
        (sign * mantissa * 2f64.powi(exponent as i32 - 129)) as f32
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The inverse of `dec_to_f32` for normal values, for tests only.
    fn f32_to_dec(v: f32) -> [u8; 4] {
        let bits = if v == 0.0 { 0 } else { v.to_bits() + (2 << 23) };
        let b = bits.to_le_bytes();
        [b[2], b[3], b[0], b[1]]
    }

    #[test]
    fn dec_floats_decode() {
        // 1.0 in VAX F is 0x4080 0x0000 (high word first, each little-endian).
        assert_eq!(dec_to_f32([0x80, 0x40, 0x00, 0x00]), 1.0);
        assert_eq!(dec_to_f32([0x80, 0xC0, 0x00, 0x00]), -1.0);
        assert_eq!(dec_to_f32([0, 0, 0, 0]), 0.0);
        for v in [0.5f32, -3.25, 1234.567, 1e-30, -7.0e30] {
            assert_eq!(dec_to_f32(f32_to_dec(v)), v);
        }
    }

    #[test]
    fn words_follow_endianness() {
        assert_eq!(Processor::Intel.u16(&[1, 2]), 0x0201);
        assert_eq!(Processor::Dec.u16(&[1, 2]), 0x0201);
        assert_eq!(Processor::Mips.u16(&[1, 2]), 0x0102);
        assert_eq!(Processor::Mips.f32(&1.5f32.to_be_bytes()), 1.5);
    }
}
