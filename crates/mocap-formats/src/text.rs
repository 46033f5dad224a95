//! What the text formats (BVH, Acclaim ASF/AMC) share: gzip input, line numbers, fast
//! number parsing, text decoding, a size bound, and an f64 rotation for Euler angles.

use crate::{Error, Format};
use mocap_core::{Quat, UpAxis, Vec3};
use std::borrow::Cow;
use std::io::Read;

/// Largest decompressed size accepted from a gzip stream, so a small hostile file cannot
/// exhaust memory.
const MAX_UNZIPPED: u64 = 2 << 30;

/// The most joint transforms (frames × joints) a reader builds, about 3.7 GB: a frame
/// costs the file a few bytes but the motion 28 bytes a joint, so without a bound a small
/// file of empty frames for a large skeleton could exhaust memory.
pub(crate) const MAX_TRANSFORMS: usize = 1 << 27;

/// Decompresses gzip input (recognised by its magic bytes); other input passes through.
pub(crate) fn gunzip(bytes: &[u8], format: Format) -> Result<Cow<'_, [u8]>, Error> {
    if !bytes.starts_with(&[0x1f, 0x8b]) {
        return Ok(Cow::Borrowed(bytes));
    }
    let mut out = Vec::new();
    flate2::read::MultiGzDecoder::new(bytes)
        .take(MAX_UNZIPPED + 1)
        .read_to_end(&mut out)
        .map_err(|e| Error::parse(format, None, format!("bad gzip stream: {e}")))?;
    if out.len() as u64 > MAX_UNZIPPED {
        return Err(Error::Limit { format, reason: "the gzip stream decompresses to more than 2 GiB".into() });
    }
    Ok(Cow::Owned(out))
}

/// The 1-based line number of a byte offset.
pub(crate) fn line_at(b: &[u8], offset: usize) -> usize {
    b[..offset.min(b.len())].iter().filter(|&&c| c == b'\n').count() + 1
}

/// Text from file bytes: UTF-8 when valid, else read as ISO-8859-1 (one char per byte).
pub(crate) fn text(bytes: &[u8]) -> String {
    match std::str::from_utf8(bytes) {
        Ok(s) => s.to_string(),
        Err(_) => bytes.iter().map(|&c| c as char).collect(),
    }
}

/// A finite number from a token.
#[inline]
pub(crate) fn number(tok: &[u8]) -> Option<f64> {
    short_decimal(tok).or_else(|| std::str::from_utf8(tok).ok()?.parse::<f64>().ok().filter(|v| v.is_finite()))
}

/// Exact powers of ten representable in an f64.
const POW10: [f64; 23] = [
    1e0, 1e1, 1e2, 1e3, 1e4, 1e5, 1e6, 1e7, 1e8, 1e9, 1e10, 1e11, 1e12, 1e13, 1e14, 1e15, 1e16, 1e17, 1e18, 1e19, 1e20,
    1e21, 1e22,
];

/// The common short decimals of motion files (`-12.345678`, `.0083333`, `1e-05`), several
/// times faster than `str::parse`, with the same result: with at most 15 digits the
/// mantissa and 10^k (k <= 22) are exact doubles, so one correctly rounded multiply or
/// divide gives the correctly rounded value (Clinger's fast path). Anything else is `None`,
/// for the general parser to decide.
#[inline]
fn short_decimal(tok: &[u8]) -> Option<f64> {
    let (negative, t) = match tok.first()? {
        b'-' => (true, &tok[1..]),
        b'+' => (false, &tok[1..]),
        _ => (false, tok),
    };
    let (mut mantissa, mut digits, mut fraction, mut dot) = (0u64, 0u32, 0i32, false);
    let mut i = 0;
    while i < t.len() {
        match t[i] {
            c @ b'0'..=b'9' => {
                mantissa = mantissa * 10 + (c - b'0') as u64;
                digits += 1;
                if digits > 15 {
                    return None;
                }
                fraction += dot as i32;
            }
            b'.' if !dot => dot = true,
            _ => break,
        }
        i += 1;
    }
    if digits == 0 {
        return None;
    }
    let mut exponent = -fraction;
    if i < t.len() {
        if t[i] | 0x20 != b'e' {
            return None;
        }
        let e = &t[i + 1..];
        let (sign, e) = match e.first()? {
            b'-' => (-1, &e[1..]),
            b'+' => (1, &e[1..]),
            _ => (1, e),
        };
        if e.is_empty() || e.len() > 3 || !e.iter().all(u8::is_ascii_digit) {
            return None;
        }
        exponent += sign * e.iter().fold(0i32, |a, &c| a * 10 + (c - b'0') as i32);
    }
    let v = mantissa as f64;
    let v = match exponent {
        0..=22 => v * POW10[exponent as usize],
        -22..=-1 => v / POW10[-exponent as usize],
        _ => return None,
    };
    Some(if negative { -v } else { v })
}

/// A rotation as an f64 unit quaternion `[w, x, y, z]`: Euler angles are composed and
/// decomposed in double precision and rounded to f32 once.
#[derive(Clone, Copy, Debug, PartialEq)]
pub(crate) struct Rot(pub(crate) [f64; 4]);

impl Rot {
    pub(crate) const IDENTITY: Rot = Rot([1.0, 0.0, 0.0, 0.0]);

    /// A rotation by `radians` about axis 0 (X), 1 (Y) or 2 (Z).
    #[inline]
    pub(crate) fn about(axis: usize, radians: f64) -> Rot {
        let (s, c) = (radians * 0.5).sin_cos();
        let mut q = [c, 0.0, 0.0, 0.0];
        q[axis + 1] = s;
        Rot(q)
    }

    /// `self` then `o` in the rotated frame (the matrix product self · o).
    #[inline]
    pub(crate) fn mul(self, o: Rot) -> Rot {
        let [aw, ax, ay, az] = self.0;
        let [bw, bx, by, bz] = o.0;
        Rot([
            aw * bw - ax * bx - ay * by - az * bz,
            aw * bx + ax * bw + ay * bz - az * by,
            aw * by - ax * bz + ay * bw + az * bx,
            aw * bz + ax * by - ay * bx + az * bw,
        ])
    }

    pub(crate) fn inverse(self) -> Rot {
        let [w, x, y, z] = self.0;
        Rot([w, -x, -y, -z])
    }

    /// This rotation, given in a file's axes with `up` up, as a Z-up quaternion: R·q·R⁻¹
    /// for the axis change R, which turns the vector part by R and keeps the scalar.
    #[inline]
    pub(crate) fn to_z_up(self, up: UpAxis) -> Quat {
        let [w, x, y, z] = self.0;
        let v = up.to_z_up(Vec3::new(x as f32, y as f32, z as f32));
        Quat::from_xyzw(v.x, v.y, v.z, w as f32).normalize()
    }

    /// The inverse of [`Rot::to_z_up`].
    pub(crate) fn from_z_up(q: Quat, up: UpAxis) -> Rot {
        let v = up.from_z_up(Vec3::new(q.x, q.y, q.z));
        let [w, x, y, z] = [q.w as f64, v.x as f64, v.y as f64, v.z as f64];
        let n = (w * w + x * x + y * y + z * z).sqrt();
        Rot([w / n, x / n, y / n, z / n])
    }

    /// `v` rotated.
    pub(crate) fn rotate(self, v: [f64; 3]) -> [f64; 3] {
        let m = self.matrix();
        [0, 1, 2].map(|i| m[i][0] * v[0] + m[i][1] * v[1] + m[i][2] * v[2])
    }

    /// The rotation matrix, row-major.
    pub(crate) fn matrix(self) -> [[f64; 3]; 3] {
        let [w, x, y, z] = self.0;
        [
            [1.0 - 2.0 * (y * y + z * z), 2.0 * (x * y - w * z), 2.0 * (x * z + w * y)],
            [2.0 * (x * y + w * z), 1.0 - 2.0 * (x * x + z * z), 2.0 * (y * z - w * x)],
            [2.0 * (x * z - w * y), 2.0 * (y * z + w * x), 1.0 - 2.0 * (x * x + y * y)],
        ]
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A small deterministic generator, so failures reproduce.
    struct Lcg(u64);
    impl Lcg {
        fn next(&mut self) -> f64 {
            self.0 = self.0.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
            (self.0 >> 11) as f64 / (1u64 << 53) as f64
        }
    }

    #[test]
    fn short_decimals_parse_like_the_standard_library() {
        let mut rng = Lcg(3);
        let fixed = ["-0", "0", "1e-05", ".0083333", "-12.345678", "1.", "+3.5E+2", "123456789012345", "7e22", "7e-22"];
        let mut cases: Vec<String> = fixed.iter().map(|s| s.to_string()).collect();
        for _ in 0..20_000 {
            let digits = 1 + (rng.next() * 15.0) as usize;
            let mut t: String = (0..digits).map(|_| char::from(b'0' + (rng.next() * 10.0) as u8)).collect();
            t.insert((rng.next() * (digits + 1) as f64) as usize, '.');
            if rng.next() < 0.5 {
                t.insert(0, '-');
            }
            if rng.next() < 0.2 {
                t += &format!("e{}", (rng.next() * 40.0) as i32 - 20);
            }
            cases.push(t);
        }
        for t in &cases {
            let want: f64 = t.parse().unwrap();
            let got = short_decimal(t.as_bytes());
            assert!(got.is_none_or(|g| g.to_bits() == want.to_bits()), "{t}: {got:?} vs {want}");
            assert_eq!(number(t.as_bytes()).map(f64::to_bits), Some(want.to_bits()), "{t}");
        }
        for bad in ["", "-", ".", "1e", "1e+", "1.2.3", "nan", "inf", "1x", "--1"] {
            assert_eq!(number(bad.as_bytes()), None, "{bad}");
        }
    }
}
