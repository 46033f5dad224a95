//! Reading C3D files into a [`MarkerTake`].

use super::header::{BLOCK, Header, MAGIC};
use super::params;
use super::processor::Processor;
use crate::io::FileBytes;
use crate::{Error, Format, MarkerFile, ReadOptions, Warnings, declaration};
use mocap_core::{
    Analog, AnalogChannel, Conventions, Declared, Event, LengthUnit, MarkerTake, Parameters, UpAxis, Vec3,
};
use rayon::prelude::*;
use std::ops::Range;

/// Frames decoded per parallel task: large enough to amortise scheduling, small enough
/// to balance two to sixteen cores.
const FRAMES_PER_TASK: usize = 2048;

/// How the data section is laid out, after reconciling header and parameters.
#[derive(Clone, Debug)]
struct Layout {
    points: usize,
    frames: usize,
    first_frame: u32,
    /// Signed POINT:SCALE; negative means float storage.
    scale: f32,
    float: bool,
    data_offset: usize,
    channels: usize,
    samples_per_frame: usize,
    frame_rate: f64,
    analog_rate: f64,
}

impl Layout {
    fn word(&self) -> usize {
        if self.float { 4 } else { 2 }
    }
    fn analog_per_frame(&self) -> usize {
        self.channels * self.samples_per_frame
    }
    fn frame_bytes(&self) -> usize {
        (self.points * 4 + self.analog_per_frame()) * self.word()
    }
}

/// Data decoded at a time, after which the reader is done with its bytes: a mapped file's
/// pages then go back (see [`read_file_bytes`]).
const SLAB_BYTES: usize = 32 << 20;

/// Reads a C3D file from its bytes.
pub fn read_bytes(bytes: &[u8], options: &ReadOptions) -> Result<MarkerFile, Error> {
    read_with(bytes, options, SLAB_BYTES, &|_| {})
}

/// Reads a C3D file from a file's bytes, handing back each slab of the data section once it
/// is decoded: an hour-long take is not held twice, as the file and as decoded.
pub(crate) fn read_file_bytes(bytes: &FileBytes, options: &ReadOptions) -> Result<MarkerFile, Error> {
    read_with(bytes, options, SLAB_BYTES, &|range| bytes.done_with(range))
}

/// Reads a C3D file from `bytes`, about `slab_bytes` of its data section at a time, calling
/// `done_with` on each byte range of it once decoded.
fn read_with(
    bytes: &[u8],
    options: &ReadOptions,
    slab_bytes: usize,
    done_with: &dyn Fn(Range<usize>),
) -> Result<MarkerFile, Error> {
    let mut warnings = Warnings::default();
    let header_block: &[u8; BLOCK] = bytes.get(..BLOCK).and_then(|b| b.try_into().ok()).ok_or_else(|| {
        Error::parse(
            Format::C3d,
            None,
            format!("the file is {} bytes, shorter than the 512-byte C3D header", bytes.len()),
        )
    })?;
    if bytes[1] != MAGIC {
        return Err(Error::parse(
            Format::C3d,
            1,
            format!("not a C3D file (byte 1 is 0x{:02x}, every C3D file has 0x50 there)", bytes[1]),
        ));
    }
    let parameter_block = bytes[0] as usize;
    if parameter_block == 0 {
        return Err(Error::parse(Format::C3d, 0, "the header points to parameter block 0 (blocks count from 1)"));
    }
    let param_start = (parameter_block - 1) * BLOCK;
    if param_start + 4 > bytes.len() {
        return Err(Error::parse(
            Format::C3d,
            0,
            format!("the header points to parameter block {parameter_block}, past the end of the file"),
        ));
    }
    let code = bytes[param_start + 3];
    // No parameter section at all: the header's data start (word 9, little-endian in Intel
    // and DEC files) is the parameter block, and no processor code is where one would be.
    let missing_params =
        Processor::from_code(code).is_none() && u16::from_le_bytes([bytes[16], bytes[17]]) as usize == parameter_block;
    let processor = Processor::from_code(code).unwrap_or_else(|| {
        if missing_params {
            return Processor::Intel;
        }
        warnings.push(
            (param_start + 3) as u64,
            format!("unknown processor code {code} (expected 84, 85 or 86); assuming Intel"),
        );
        Processor::Intel
    });
    let header = Header::parse(header_block, processor);
    // Blocks the parameter section declares (at least one): data cannot start inside them.
    let params_end =
        if missing_params { parameter_block } else { parameter_block + (bytes[param_start + 2] as usize).max(1) };
    let parameters = if missing_params && header_is_usable(&header, parameter_block, bytes.len()) {
        // The data starts where the parameters would: there are none.
        warnings.push(
            16,
            "the file has no parameter section (the header's data start is its parameter block); reading it \
             from the header alone: labels Point1..., units mm",
        );
        Parameters::default()
    } else {
        match params::parse(bytes, param_start, processor, &mut warnings) {
            Ok(ps) => ps,
            Err(e) if header_is_usable(&header, parameter_block, bytes.len()) => {
                warnings.push(
                    param_start as u64,
                    format!("{e}; reading the file from the header alone: labels Point1..., units mm"),
                );
                Parameters::default()
            }
            Err(e) => return Err(e),
        }
    };
    let layout = resolve_layout(bytes.len(), &header, &parameters, params_end, &mut warnings)?;

    let declared_units = strings(&parameters, "POINT", "UNITS").into_iter().next().filter(|u| !u.is_empty());
    let unit = match (options.unit, declared_units.as_deref().map(LengthUnit::parse_lenient)) {
        (Some(u), _) => u,
        (None, Some(Some(u))) => u,
        (None, Some(None)) => {
            warnings.push(
                None,
                format!(
                    "POINT:UNITS `{}` is not a length unit; assuming mm",
                    declared_units.as_deref().unwrap_or_default()
                ),
            );
            LengthUnit::Millimetre
        }
        (None, None) => {
            if layout.points > 0 {
                warnings.push(None, "POINT:UNITS is absent; assuming mm (use --units to override)");
            }
            LengthUnit::Millimetre
        }
    };
    let up = options.up.unwrap_or_else(|| declared_up(&parameters, &mut warnings));
    let source = Conventions { unit, up };

    let mut take =
        MarkerTake::new(layout.frame_rate, point_labels(&parameters, layout.points, &mut warnings), layout.frames);
    take.first_frame = layout.first_frame;
    take.descriptions = padded(concatenated_strings(&parameters, "POINT", "DESCRIPTIONS"), layout.points, String::new);
    take.source = source;
    let y_screen = strings(&parameters, "POINT", "Y_SCREEN").into_iter().next().unwrap_or_default();
    take.declared = Declared {
        unit: declaration(
            options.unit.is_some(),
            declared_units.as_deref().and_then(LengthUnit::parse_lenient).is_some(),
        ),
        up: declaration(options.up.is_some(), y_screen.trim_start_matches(['+', '-']).parse::<UpAxis>().is_ok()),
    };
    // Past the end only when no frame has any bytes: then nothing is read from it.
    let data = bytes.get(layout.data_offset..).unwrap_or_default();
    let (mut analog, analog_scaling) = analog_channels(&layout, &parameters, &mut warnings);
    let frame_bytes = layout.frame_bytes().max(1);
    let slab = (slab_bytes / frame_bytes).max(1);
    for start in (0..layout.frames).step_by(slab) {
        let frames = start..(start + slab).min(layout.frames);
        decode_points(data, &layout, processor, source, &mut take, frames.clone());
        decode_analog(data, &layout, processor, &analog_scaling, &mut analog, frames.clone());
        let bytes = (layout.data_offset + frames.start * frame_bytes)..(layout.data_offset + frames.end * frame_bytes);
        done_with(bytes);
    }
    take.analog = analog;
    take.events = events(&parameters, &header);
    if let Some(n) = count(&parameters, "ROTATION", "USED").filter(|&n| n > 0) {
        warnings.push(
            None,
            format!(
                "the file holds C3D rotation data ({n} rotations per frame, ROTATION group) in a section of its \
                 own, which is not read: only points, analog and events are (writing the take as C3D is refused)"
            ),
        );
    }
    take.parameters = parameters;
    let storage = format!("{}-{}", processor.name(), if layout.float { "float" } else { "int16" });
    Ok(MarkerFile { take, declared_units, warnings, storage: Some(storage) })
}

/// Whether the header alone describes a readable file: a positive rate, a frame range, a
/// finite nonzero scale, a data start after the parameter block, and the declared frames
/// all in the file. Files without (usable) parameters are read from it, as the
/// standard's header-only readers do.
fn header_is_usable(header: &Header, parameter_block: usize, len: usize) -> bool {
    let word = if header.scale < 0.0 { 4 } else { 2 };
    let frame_bytes = (header.point_count as usize * 4 + header.analog_per_frame as usize) * word;
    let frames = (header.last_frame as usize + 1).saturating_sub(header.first_frame as usize);
    let data_offset = (header.data_start as usize).saturating_sub(1) * BLOCK;
    header.frame_rate.is_finite()
        && header.frame_rate > 0.0
        && header.scale.is_finite()
        && header.scale != 0.0
        && header.first_frame > 0
        && frames > 0
        && frame_bytes > 0
        && header.data_start as usize >= parameter_block
        && data_offset + frames * frame_bytes <= len
}

/// Reconciles header and parameters. Parameters win (they are what editors update)
/// unless the file's size says the header is right; disagreements are warnings, and the
/// data actually present bounds the frame count. `params_end` is the first block after
/// the parameter section.
fn resolve_layout(
    len: usize,
    header: &Header,
    ps: &Parameters,
    params_end: usize,
    w: &mut Warnings,
) -> Result<Layout, Error> {
    let used = count(ps, "POINT", "USED");
    let points = used.map_or(header.point_count as usize, |n| n as usize);
    let scale = match float(ps, "POINT", "SCALE") {
        Some(s) if s.is_finite() => {
            if s.signum() != header.scale.signum() && header.scale != 0.0 {
                w.push(
                    12,
                    format!(
                        "header scale {} and POINT:SCALE {s} disagree on the storage; using POINT:SCALE",
                        header.scale
                    ),
                );
            } else if (s - header.scale).abs() > 1e-6 * s.abs() && header.scale != 0.0 {
                w.push(12, format!("header scale {} and POINT:SCALE {s} differ; using POINT:SCALE (if sizes look wrong, the header may be right)", header.scale));
            }
            s
        }
        _ => header.scale,
    };
    if !scale.is_finite() {
        return Err(Error::parse(Format::C3d, 12, format!("the point scale is {scale}")));
    }
    let frame_rate = match float(ps, "POINT", "RATE") {
        Some(r) if r.is_finite() && r > 0.0 => decimal(r),
        _ if header.frame_rate.is_finite() && header.frame_rate > 0.0 => decimal(header.frame_rate),
        _ => {
            w.push(20, "neither the header nor POINT:RATE gives a positive frame rate; using 0");
            0.0
        }
    };
    let data_start = match count(ps, "POINT", "DATA_START") {
        // Both say a block the parameter section's block count claims, past its first
        // block: the count is what is wrong (c3d.org's MACsample says 8 blocks from block 2
        // and its data starts at block 8).
        Some(b)
            if b as usize > header.parameter_block as usize
                && (b as usize) < params_end
                && b == header.data_start as u32 =>
        {
            w.push(
                2,
                format!(
                    "the parameter section says it runs to block {}, but the header and POINT:DATA_START both \
                     start the data at block {b}; using block {b}",
                    params_end - 1
                ),
            );
            b as usize
        }
        Some(b) if b > 0 && (b as usize) < params_end => {
            // Into the header or the parameters: the header's word may still be right.
            let by_header = header.data_start as usize;
            if by_header < params_end || (by_header - 1) * BLOCK > len {
                return Err(Error::parse(
                    Format::C3d,
                    16,
                    format!(
                        "POINT:DATA_START says the data starts at block {b}, inside the header or the parameter \
                         section (blocks 1-{}), and the header's block {by_header} does not fit the file either",
                        params_end - 1
                    ),
                ));
            }
            w.push(
                16,
                format!(
                    "POINT:DATA_START says block {b}, inside the header or the parameter section (blocks 1-{}); \
                     using the header's block {by_header}",
                    params_end - 1
                ),
            );
            by_header
        }
        Some(b) if b > 0 => {
            if b != header.data_start as u32 && header.data_start > 0 {
                w.push(
                    16,
                    format!(
                        "header says data starts at block {}, POINT:DATA_START says {b}; using POINT:DATA_START",
                        header.data_start
                    ),
                );
            }
            b as usize
        }
        Some(_) | None if header.data_start > 0 => {
            if count(ps, "POINT", "DATA_START").is_some() {
                w.push(16, format!("POINT:DATA_START is 0; using the header's block {}", header.data_start));
            }
            header.data_start as usize
        }
        _ => {
            return Err(Error::parse(
                Format::C3d,
                16,
                "neither the header nor POINT:DATA_START says where the data starts",
            ));
        }
    };
    let data_offset = (data_start - 1) * BLOCK;

    // Frame count: TRIAL:ACTUAL_*_FIELD hold 32-bit frame numbers for long takes,
    // POINT:FRAMES is 16-bit, the header's first/last are 16-bit too.
    let trial = trial_range(ps);
    let header_frames = if header.last_frame >= header.first_frame && header.last_frame > 0 {
        Some((header.last_frame - header.first_frame) as u32 + 1)
    } else {
        None
    };
    let first_frame = trial.map_or(header.first_frame as u32, |(s, _)| s);
    let frames = match (count(ps, "POINT", "FRAMES"), trial) {
        (_, Some((s, e))) if e >= s && e - s + 1 > 65535 => e - s + 1,
        (Some(n), _) if n > 0 => {
            if let Some(h) = header_frames
                && h != n
            {
                w.push(8, format!("header says {h} frames, POINT:FRAMES says {n}; using POINT:FRAMES"));
            }
            n
        }
        (_, Some((s, e))) if e >= s => e - s + 1,
        _ => header_frames.unwrap_or(0),
    } as usize;

    let channels = match count(ps, "ANALOG", "USED") {
        Some(n) => n as usize,
        // No ANALOG group at all (a header-only file): the header's words say it.
        None if ps.group("ANALOG").is_none() && header.analog_per_frame > 0 => {
            header.analog_per_frame as usize / header.analog_samples_per_frame.max(1) as usize
        }
        None => 0,
    };
    let analog_rate_param = float(ps, "ANALOG", "RATE").filter(|r| r.is_finite() && *r > 0.0).map(|r| {
        if frame_rate > 0.0 {
            whole_analog_rate(decimal(r), frame_rate, header.analog_per_frame as usize, channels, w)
        } else {
            decimal(r)
        }
    });
    let samples_per_frame = if channels == 0 {
        0
    } else if let Some(ar) = analog_rate_param.filter(|_| frame_rate > 0.0) {
        // A corrupt rate could ask for billions of samples per frame; C3D counts them in 16 bits.
        (ar / frame_rate).round().clamp(1.0, 65535.0) as usize
    } else if header.analog_samples_per_frame > 0 {
        header.analog_samples_per_frame as usize
    } else {
        (header.analog_per_frame as usize / channels).max(1)
    };
    let mut layout = Layout {
        points,
        frames,
        first_frame,
        scale,
        float: scale < 0.0,
        data_offset,
        channels,
        samples_per_frame,
        frame_rate,
        analog_rate: analog_rate_param.unwrap_or(frame_rate * samples_per_frame as f64),
    };
    if let Some(n) = used
        && n != header.point_count as u32
    {
        // The data layout hangs on this too: believe the count under which the declared
        // frames fit the file (POINT:USED when both do).
        let in_file = len.saturating_sub(data_offset);
        let fits = |p: usize| frames.saturating_mul((p * 4 + layout.analog_per_frame()) * layout.word()) <= in_file;
        let by_header = header.point_count as usize;
        if !fits(layout.points) && fits(by_header) {
            w.push(
                2,
                format!(
                    "header says {by_header} points, POINT:USED says {n}; the {frames} declared frames fit the file \
                     only with {by_header}; using the header"
                ),
            );
            layout.points = by_header;
        } else {
            w.push(2, format!("header says {by_header} points, POINT:USED says {n}; using POINT:USED"));
        }
    }
    let points = layout.points;
    if channels > 0 && layout.analog_per_frame() != header.analog_per_frame as usize {
        // The data layout hangs on this: believe whichever the file's size supports.
        let by_header = header.analog_per_frame as usize;
        let fits =
            |apf: usize| frames.saturating_mul((points * 4 + apf) * layout.word()) <= len.saturating_sub(data_offset);
        if !fits(layout.analog_per_frame()) && fits(by_header) && by_header.is_multiple_of(channels) {
            w.push(4, format!("ANALOG parameters give {} analog values per frame but only the header's {by_header} fit the file; using the header", layout.analog_per_frame()));
            layout.samples_per_frame = by_header / channels;
            layout.analog_rate = frame_rate * layout.samples_per_frame as f64;
        } else {
            w.push(
                4,
                format!(
                    "header says {by_header} analog values per frame, ANALOG parameters {}; using the parameters",
                    layout.analog_per_frame()
                ),
            );
        }
    }
    if scale == 0.0 && layout.frame_bytes() > 0 {
        w.push(12, "the point scale is 0; reading points as integers with scale 1");
        layout.scale = 1.0;
    }
    if data_offset > len && layout.frame_bytes() > 0 {
        return Err(Error::parse(
            Format::C3d,
            16,
            format!("the data section starts at byte {data_offset}, past the end of the file ({len} bytes)"),
        ));
    }
    if let Some(available) = len.saturating_sub(data_offset).checked_div(layout.frame_bytes())
        && available < frames
    {
        w.push(
            len as u64,
            format!("the file holds {available} whole frames of the {frames} it declares; reading {available}"),
        );
        layout.frames = available;
    }
    Ok(layout)
}

/// The analog rate the data are laid out at. An `ANALOG:RATE` that is no whole multiple of
/// the point rate cannot be: a frame holds a whole number of samples. The header's analog
/// words per frame then say how many (c3dorg_s11_evart.c3d: 1000 Hz at 60 Hz, the header 17
/// samples of 28 channels; with 17 every marker moves smoothly from frame to frame and the 243
/// frames fill the file, while 16, the whole part ezc3d takes, reads frame 1's first seven
/// points from frame 0's last analog sample and drifts further each frame), else the nearest
/// whole number; either with a warning.
fn whole_analog_rate(rate: f64, frame_rate: f64, analog_words: usize, channels: usize, w: &mut Warnings) -> f64 {
    let ratio = rate / frame_rate;
    if (ratio - ratio.round()).abs() <= 1e-3 || ratio < 1.0 {
        return rate;
    }
    let (samples, from) = match analog_words.checked_div(channels) {
        Some(s) if s > 0 && s * channels == analog_words => (s as f64, "the header's"),
        _ => (ratio.round(), "the nearest whole"),
    };
    let whole = samples * frame_rate;
    w.push(
        None,
        format!(
            "ANALOG:RATE {rate} Hz is not a whole multiple of the point rate {frame_rate} Hz; reading {from} \
             {samples} analog samples per frame ({whole} Hz)"
        ),
    );
    whole
}

/// Decodes the points of `frames` into `take`.
fn decode_points(
    data: &[u8],
    layout: &Layout,
    p: Processor,
    conv: Conventions,
    take: &mut MarkerTake,
    frames: Range<usize>,
) {
    let n = layout.points;
    if n == 0 || layout.frames == 0 {
        return;
    }
    let frame_bytes = layout.frame_bytes();
    let scale = layout.scale.abs();
    let metres = conv.unit.metres() as f32;
    let residual_metres = scale * metres;
    let chunk = n * FRAMES_PER_TASK;
    let cells = frames.start * n..frames.end * n;
    take.positions[cells.clone()]
        .par_chunks_mut(chunk)
        .zip(take.valid[cells.clone()].par_chunks_mut(chunk))
        .zip(take.residuals[cells.clone()].par_chunks_mut(chunk))
        .zip(take.camera_masks[cells].par_chunks_mut(chunk))
        .enumerate()
        .for_each(|(task, (((pos, valid), res), cam))| {
            let first = frames.start + task * FRAMES_PER_TASK;
            for (f, (((pos, valid), res), cam)) in pos
                .chunks_exact_mut(n)
                .zip(valid.chunks_exact_mut(n))
                .zip(res.chunks_exact_mut(n))
                .zip(cam.chunks_exact_mut(n))
                .enumerate()
            {
                let frame = &data[(first + f) * frame_bytes..];
                for i in 0..n {
                    let (v, word) = if layout.float {
                        let b = &frame[16 * i..16 * i + 16];
                        let v = Vec3::new(p.f32(b), p.f32(&b[4..]), p.f32(&b[8..]));
                        let w = p.f32(&b[12..]);
                        // The fourth float holds the residual word as an integer value;
                        // negative (or NaN) marks the point invalid. Some writers leave
                        // junk above the 16-bit range there (1.7e38): valid, but no
                        // residual or cameras can be read from it.
                        let word = match w {
                            w if w.is_nan() || w < 0.0 || !v.is_finite() => None,
                            w if w > 65535.0 => Some(0),
                            w => Some(w as u32),
                        };
                        (v, word)
                    } else {
                        let b = &frame[8 * i..8 * i + 8];
                        let v = Vec3::new(p.i16(b) as f32, p.i16(&b[2..]) as f32, p.i16(&b[4..]) as f32) * scale;
                        let w = p.i16(&b[6..]);
                        (v, (w >= 0).then_some(w as u32))
                    };
                    if let Some(word) = word {
                        pos[i] = conv.up.to_z_up(v) * metres;
                        valid[i] = true;
                        // Low byte: residual in units of |POINT:SCALE|; high byte: cameras.
                        res[i] = (word & 0xff) as f32 * residual_metres;
                        cam[i] = (word >> 8) as u8;
                    }
                }
            }
        });
}

/// How each analog channel's stored values become physical ones.
struct AnalogScaling {
    unsigned: bool,
    offsets: Vec<f32>,
    gains: Vec<f32>,
}

/// The analog channels the parameters describe, their samples zero until decoded.
fn analog_channels(layout: &Layout, ps: &Parameters, w: &mut Warnings) -> (Analog, AnalogScaling) {
    let channels = layout.channels;
    let spf = layout.samples_per_frame;
    let mut analog = Analog { rate: layout.analog_rate, general_scale: 1.0, ..Analog::default() };
    if channels == 0 {
        return (analog, AnalogScaling { unsigned: false, offsets: Vec::new(), gains: Vec::new() });
    }
    let general_scale = float(ps, "ANALOG", "GEN_SCALE").filter(|g| g.is_finite()).unwrap_or(1.0);
    let unsigned = analog_is_unsigned(ps);
    let mut scales = concatenated_floats(ps, "ANALOG", "SCALE", false);
    // An offset of -32768 can only mean +32768 (the midpoint of unsigned 16-bit samples,
    // which a signed parameter cannot hold): unused channels of such files sit at 32768.
    let mut offsets: Vec<f32> = concatenated_floats(ps, "ANALOG", "OFFSET", unsigned)
        .into_iter()
        .map(|o| if o == -32768.0 { 32768.0 } else { o })
        .collect();
    if scales.len() < channels && ps.get("ANALOG", "SCALE").is_some() {
        w.push(None, format!("ANALOG:SCALE has {} values for {channels} channels; using 1 for the rest", scales.len()));
    }
    if offsets.len() < channels && ps.get("ANALOG", "OFFSET").is_some() {
        w.push(
            None,
            format!("ANALOG:OFFSET has {} values for {channels} channels; using 0 for the rest", offsets.len()),
        );
    }
    scales.resize(channels.max(scales.len()), 1.0);
    offsets.resize(channels.max(offsets.len()), 0.0);
    let labels = padded(concatenated_strings(ps, "ANALOG", "LABELS"), channels, String::new);
    let labels =
        labels.into_iter().enumerate().map(|(i, l)| if l.is_empty() { format!("Channel{}", i + 1) } else { l });
    let descriptions = padded(concatenated_strings(ps, "ANALOG", "DESCRIPTIONS"), channels, String::new);
    let units = padded(concatenated_strings(ps, "ANALOG", "UNITS"), channels, String::new);
    analog.channels = labels
        .zip(descriptions)
        .zip(units)
        .enumerate()
        .map(|(c, ((label, description), unit))| AnalogChannel {
            label,
            description,
            unit,
            scale: scales[c],
            offset: offsets[c],
        })
        .collect();
    analog.general_scale = general_scale;
    let samples = layout.frames * spf;
    analog.sample_count = samples;
    analog.values = vec![0.0; channels * samples];
    let gains = (0..channels).map(|c| scales[c] * general_scale).collect();
    (analog, AnalogScaling { unsigned, offsets, gains })
}

/// Decodes the analog samples of `frames` into `analog` (channel-major).
fn decode_analog(
    data: &[u8],
    layout: &Layout,
    p: Processor,
    scaling: &AnalogScaling,
    analog: &mut Analog,
    frames: Range<usize>,
) {
    let (channels, spf) = (layout.channels, layout.samples_per_frame);
    if channels == 0 {
        return;
    }
    let samples = analog.sample_count;
    let frame_bytes = layout.frame_bytes();
    let word = layout.word();
    let point_bytes = layout.points * 4 * word;
    analog.values.par_chunks_mut(samples.max(1)).enumerate().for_each(|(c, out)| {
        let (offset, gain) = (scaling.offsets[c], scaling.gains[c]);
        for f in frames.clone() {
            let block = &data[f * frame_bytes + point_bytes..];
            for s in 0..spf {
                let b = &block[(s * channels + c) * word..];
                let raw = match (layout.float, scaling.unsigned) {
                    (true, _) => p.f32(b),
                    (false, false) => p.i16(b) as f32,
                    (false, true) => p.u16(b) as f32,
                };
                out[f * spf + s] = (raw - offset) * gain;
            }
        }
    });
}

fn events(ps: &Parameters, header: &Header) -> Vec<Event> {
    let used = count(ps, "EVENT", "USED").unwrap_or(0) as usize;
    if used > 0 {
        let times = ps.get("EVENT", "TIMES").map(|p| p.floats()).unwrap_or_default();
        let labels = padded(concatenated_strings(ps, "EVENT", "LABELS"), used, String::new);
        let contexts = padded(concatenated_strings(ps, "EVENT", "CONTEXTS"), used, String::new);
        let descriptions = padded(concatenated_strings(ps, "EVENT", "DESCRIPTIONS"), used, String::new);
        return (0..used)
            .map(|i| Event {
                label: labels[i].clone(),
                context: contexts[i].clone(),
                description: descriptions[i].clone(),
                // TIMES is [2, n]: minutes, then seconds.
                time: decimal(times.get(2 * i).copied().unwrap_or(0.0)) * 60.0
                    + decimal(times.get(2 * i + 1).copied().unwrap_or(0.0)),
            })
            .collect();
    }
    header
        .events
        .iter()
        .map(|(time, label, _)| Event {
            label: label.clone(),
            context: String::new(),
            description: String::new(),
            time: decimal(*time),
        })
        .collect()
}

/// Labels for `n` points from POINT:LABELS, LABELS2, ...; unnamed points get `PointN`.
fn point_labels(ps: &Parameters, n: usize, w: &mut Warnings) -> Vec<String> {
    let labels = concatenated_strings(ps, "POINT", "LABELS");
    if labels.len() < n {
        w.push(None, format!("POINT:LABELS names {} of {n} points; naming the rest PointN", labels.len()));
    }
    let mut labels = padded(labels, n, String::new);
    for (i, l) in labels.iter_mut().enumerate() {
        if l.is_empty() {
            *l = format!("Point{}", i + 1);
        }
    }
    labels
}

/// The declared up axis, from POINT:Y_SCREEN (`+Z`, `+Y`...); Z when absent.
fn declared_up(ps: &Parameters, w: &mut Warnings) -> UpAxis {
    let Some(y_screen) = strings(ps, "POINT", "Y_SCREEN").into_iter().next().filter(|s| !s.is_empty()) else {
        return UpAxis::Z;
    };
    if y_screen.starts_with('-') {
        w.push(None, format!("POINT:Y_SCREEN is `{y_screen}`: a downward axis; treating it as up"));
    }
    y_screen.trim_start_matches(['+', '-']).parse().unwrap_or_else(|_| {
        w.push(None, format!("POINT:Y_SCREEN `{y_screen}` is not an axis; assuming Z up"));
        UpAxis::Z
    })
}

/// TRIAL:ACTUAL_START_FIELD and ACTUAL_END_FIELD: each two 16-bit words, low word first.
fn trial_range(ps: &Parameters) -> Option<(u32, u32)> {
    let field = |name| {
        let p = ps.get("TRIAL", name)?;
        let v = p.floats();
        let lo = *v.first()? as i32 as u16 as u32;
        let hi = v.get(1).map_or(0, |&h| h as i32 as u16 as u32);
        Some(lo | hi << 16)
    };
    Some((field("ACTUAL_START_FIELD")?, field("ACTUAL_END_FIELD")?))
}

fn count(ps: &Parameters, group: &str, name: &str) -> Option<u32> {
    ps.get(group, name)?.count()
}

fn float(ps: &Parameters, group: &str, name: &str) -> Option<f32> {
    ps.get(group, name)?.float()
}

fn strings(ps: &Parameters, group: &str, name: &str) -> Vec<String> {
    ps.get(group, name).map(|p| p.strings()).unwrap_or_default()
}

/// `NAME`, `NAME2`, `NAME3`...: files with more than 255 entries continue a list in
/// numbered parameters.
fn continuation<'a>(ps: &'a Parameters, group: &str, name: &str) -> impl Iterator<Item = &'a mocap_core::Parameter> {
    let group = group.to_string();
    let name = name.to_string();
    (1..).map_while(move |i| if i == 1 { ps.get(&group, &name) } else { ps.get(&group, &format!("{name}{i}")) })
}

fn concatenated_strings(ps: &Parameters, group: &str, name: &str) -> Vec<String> {
    continuation(ps, group, name).flat_map(|p| p.strings()).collect()
}

/// Numbers of a list parameter; `unsigned` reads 16-bit integers as 0..=65535.
fn concatenated_floats(ps: &Parameters, group: &str, name: &str, unsigned: bool) -> Vec<f32> {
    continuation(ps, group, name)
        .flat_map(|p| match (&p.data, unsigned) {
            (mocap_core::ParamData::Int(v), true) => v.iter().map(|&i| i as u16 as f32).collect(),
            _ => p.floats(),
        })
        .collect()
}

/// Whether `ANALOG:FORMAT` says the analog words (and offsets) are unsigned.
fn analog_is_unsigned(ps: &Parameters) -> bool {
    ps.get("ANALOG", "FORMAT")
        .and_then(|p| p.strings().into_iter().next())
        .is_some_and(|f| f.eq_ignore_ascii_case("UNSIGNED"))
}

/// The f64 nearest the shortest decimal that reads back as `x`: files store rates as
/// f32, and 65.053 should stay 65.053, not become 65.05300140380859.
fn decimal(x: f32) -> f64 {
    x.to_string().parse().unwrap_or(x as f64)
}

fn padded<T>(mut v: Vec<T>, n: usize, fill: impl FnMut() -> T) -> Vec<T> {
    v.truncate(n);
    v.resize_with(n, fill);
    v
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::WriteOptions;
    use crate::c3d::{Storage, write};
    use std::cell::RefCell;

    /// 5 markers with gaps and 3 analog channels at 4 samples a frame, 700 frames.
    fn take() -> MarkerTake {
        let mut take = MarkerTake::new(100.0, (0..5).map(|m| format!("M{m}")).collect(), 700);
        for f in 0..700 {
            for m in (0..5).filter(|m| (f / 30 + m) % 4 != 0) {
                take.set_position(f, m, Vec3::new(f as f32 * 1e-3, m as f32 * 0.1, 1.0 + (f as f32 * 0.05).sin()));
            }
        }
        let samples = 700 * 4;
        take.analog = Analog {
            rate: 400.0,
            channels: (0..3)
                .map(|c| AnalogChannel { label: format!("A{c}"), scale: 1.0, ..Default::default() })
                .collect(),
            sample_count: samples,
            values: (0..3 * samples).map(|i| ((i * 7919) % 1000) as f32).collect(),
            general_scale: 1.0,
        };
        take
    }

    #[test]
    fn a_take_read_a_slab_at_a_time_is_the_take_read_whole() {
        for storage in [Storage::Int16, Storage::Float] {
            let mut bytes = Vec::new();
            write(&take(), &mut bytes, &WriteOptions { c3d_storage: storage, ..Default::default() }).unwrap();
            let whole = read_bytes(&bytes, &ReadOptions::default()).unwrap().take;
            let handed_back = RefCell::new(Vec::new());
            // 37 frames' bytes and a little: slabs of 37 frames, the last one short.
            let frame_bytes = (5 * 4 + 3 * 4) * if storage == Storage::Float { 4 } else { 2 };
            let slabbed =
                read_with(&bytes, &ReadOptions::default(), 37 * frame_bytes + 5, &|r| handed_back.borrow_mut().push(r))
                    .unwrap()
                    .take;
            assert_eq!(slabbed, whole, "{storage:?}");
            assert_eq!(whole.analog.sample_count, 700 * 4);
            // Every byte of the data section handed back once, in order, a slab at a time.
            let ranges = handed_back.into_inner();
            assert_eq!(ranges.len(), 700usize.div_ceil(37), "{storage:?}");
            assert!(ranges.windows(2).all(|w| w[0].end == w[1].start), "{storage:?}");
            assert_eq!(ranges.last().unwrap().end - ranges[0].start, 700 * frame_bytes, "{storage:?}");
        }
    }
}
