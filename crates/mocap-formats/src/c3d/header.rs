//! The 512-byte C3D header block.

use super::processor::Processor;

/// Byte 1 of every C3D file.
pub const MAGIC: u8 = 0x50;
/// The key that marks 4-character event labels (and the label/range section) as present.
pub const KEY: u16 = 12345;
/// Bytes in a block: every C3D section starts on a block boundary.
pub const BLOCK: usize = 512;

/// The fields of the header; the parameter section repeats and overrides most of them.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Header {
    /// 1-based block number of the parameter section.
    pub parameter_block: u8,
    /// Number of 3D points per frame.
    pub point_count: u16,
    /// Analog measurements per 3D frame (channels times samples per frame).
    pub analog_per_frame: u16,
    /// First frame number (1-based).
    pub first_frame: u16,
    /// Last frame number.
    pub last_frame: u16,
    /// Maximum interpolation gap, in frames.
    pub max_gap: u16,
    /// Point scale; negative means float storage.
    pub scale: f32,
    /// 1-based block number of the data section.
    pub data_start: u16,
    /// Analog samples per 3D frame.
    pub analog_samples_per_frame: u16,
    /// Point frame rate.
    pub frame_rate: f32,
    /// Header events: (time in seconds, label, displayed).
    pub events: Vec<(f32, String, bool)>,
}

impl Header {
    /// Parses the first 512 bytes with the given processor's number formats.
    pub fn parse(b: &[u8; BLOCK], p: Processor) -> Header {
        let w = |word: usize| p.u16(&b[2 * (word - 1)..]);
        let event_count = if w(150) == KEY { (w(151) as usize).min(18) } else { 0 };
        let events = (0..event_count)
            .map(|i| {
                let time = p.f32(&b[304 + 4 * i..]);
                let label = String::from_utf8_lossy(&b[396 + 4 * i..400 + 4 * i])
                    .trim_matches(|c: char| c == '\0' || c.is_whitespace())
                    .to_string();
                (time, label, b[376 + i] != 0)
            })
            .collect();
        Header {
            parameter_block: b[0],
            point_count: w(2),
            analog_per_frame: w(3),
            first_frame: w(4),
            last_frame: w(5),
            max_gap: w(6),
            scale: p.f32(&b[12..]),
            data_start: w(9),
            analog_samples_per_frame: w(10),
            frame_rate: p.f32(&b[20..]),
            events,
        }
    }

    /// Serialises the header in Intel format.
    pub fn to_intel_bytes(&self) -> [u8; BLOCK] {
        let mut b = [0u8; BLOCK];
        b[0] = self.parameter_block;
        b[1] = MAGIC;
        let mut put = |word: usize, v: u16| b[2 * (word - 1)..2 * word].copy_from_slice(&v.to_le_bytes());
        put(2, self.point_count);
        put(3, self.analog_per_frame);
        put(4, self.first_frame);
        put(5, self.last_frame);
        put(6, self.max_gap);
        put(9, self.data_start);
        put(10, self.analog_samples_per_frame);
        let n = self.events.len().min(18);
        if n > 0 {
            put(150, KEY);
            put(151, n as u16);
        }
        b[12..16].copy_from_slice(&self.scale.to_le_bytes());
        b[20..24].copy_from_slice(&self.frame_rate.to_le_bytes());
        for (i, (time, label, shown)) in self.events.iter().take(18).enumerate() {
            b[304 + 4 * i..308 + 4 * i].copy_from_slice(&time.to_le_bytes());
            b[376 + i] = *shown as u8;
            let mut l = [b' '; 4];
            for (d, s) in l.iter_mut().zip(label.bytes()) {
                *d = s;
            }
            b[396 + 4 * i..400 + 4 * i].copy_from_slice(&l);
        }
        b
    }
}
