//! TRC marker files (OpenSim / Motion Analysis).
//!
//! A TRC file is text: five header lines, an optional blank line, then one row per frame.
//!
//! ```text
//! PathFileType  4  (X/Y/Z)  walk.trc
//! DataRate  CameraRate  NumFrames  NumMarkers  Units  OrigDataRate  OrigDataStartFrame  OrigNumFrames
//! 100  100  2  1  mm  100  1  2
//! Frame#  Time  LFWT
//!               X1  Y1  Z1
//!
//! 1  0.000000  12.5  1040.25  -3.75
//! 2  0.010000
//! ```
//!
//! Cells are separated by tabs (or commas, detected from the header keys); a blank cell,
//! a missing trailing cell or `NaN` marks a marker as not measured in that frame.
//!
//! TRC declares a unit but no axes. OpenSim, the main producer, is Y up, so the reader
//! assumes Y up unless [`ReadOptions::up`] says otherwise.
//!
//! The writer uses OpenSim's layout (tabs, LF), writes Y up unless [`WriteOptions::up`]
//! says otherwise (whatever the take's source axis), stores each coordinate with Rust's
//! shortest round-trip formatting of the `f32` in the file's unit (exact for `f32`,
//! never in exponent notation), and leaves blank cells for markers not measured. The
//! first header line names no file, since the writer does not know one.

use crate::{Error, Format, MarkerFile, ReadOptions, Warnings, WriteOptions, declaration, put};
use mocap_core::{Conventions, Declaration, Declared, LengthUnit, MarkerTake, UpAxis, Vec3};
use std::io::Write;

/// The header keys, in the order OpenSim writes them.
const HEADER_KEYS: &str =
    "DataRate\tCameraRate\tNumFrames\tNumMarkers\tUnits\tOrigDataRate\tOrigDataStartFrame\tOrigNumFrames";

/// Past this many positions per byte of file (plus a fixed allowance), rows that leave
/// trailing cells out would make the take grow faster than the input; a hostile file
/// could otherwise ask for gigabytes from a few megabytes.
const MAX_POSITIONS_PER_BYTE: usize = 2;
const POSITION_ALLOWANCE: usize = 1 << 22;

/// Reads a TRC file from its bytes.
pub fn read_bytes(bytes: &[u8], options: &ReadOptions) -> Result<MarkerFile, Error> {
    if bytes.trim_ascii().is_empty() {
        return Err(Error::parse(Format::Trc, 0, "empty file"));
    }
    let mut lines = Lines::new(bytes);
    let mut header_line = |read: usize| {
        lines.next().ok_or_else(|| {
            Error::parse(
                Format::Trc,
                bytes.len() as u64,
                format!(
                    "truncated header: the file ends after {read} of the 5 header lines \
                     (PathFileType, keys, values, marker labels, coordinate labels)"
                ),
            )
        })
    };
    let path_line = header_line(0)?;
    let keys_line = header_line(1)?;
    let values_line = header_line(2)?;
    let labels_line = header_line(3)?;
    let coords_line = header_line(4)?;

    if !path_line.text.starts_with(b"PathFileType") {
        return Err(Error::parse(
            Format::Trc,
            path_line.offset as u64,
            "not a TRC file: the first line does not start with `PathFileType`",
        ));
    }
    let sep = if keys_line.text.contains(&b'\t') || !keys_line.text.contains(&b',') { b'\t' } else { b',' };
    let mut warnings = Warnings::default();
    let header = Header::parse(&keys_line, &values_line, sep, &mut warnings)?;
    let labels = marker_labels(&labels_line, &coords_line, sep, &mut warnings);
    let markers = labels.len();
    if let Some(declared) = header.num_markers
        && declared != markers
    {
        warnings.push(
            values_line.offset as u64,
            format!("the header says NumMarkers {declared} but the labels name {markers} markers; using {markers}"),
        );
    }

    let source = Conventions { unit: options.unit.unwrap_or(header.unit), up: options.up.unwrap_or(UpAxis::Y) };
    let rows = read_rows(bytes, lines, sep, &labels, source, header.num_frames)?;
    if let Some(declared) = header.num_frames
        && declared != rows.count
    {
        warnings.push(
            values_line.offset as u64,
            format!("the header says NumFrames {declared} but the file has {} rows; using the rows", rows.count),
        );
    }
    if let Some(line) = rows.extra_cells_line {
        warnings.push(
            None,
            format!(
                "rows from line {line} on have values beyond the {markers} labelled markers; \
                 they were ignored"
            ),
        );
    }

    let n = rows.valid.len();
    let mut take = MarkerTake::new(header.rate, labels, 0);
    take.first_frame = rows.first_frame.or(header.first_frame).unwrap_or(1);
    take.frames = rows.count;
    take.positions = rows.positions;
    take.valid = rows.valid;
    take.residuals = vec![0.0; n];
    take.camera_masks = vec![0; n];
    take.source = source;
    let stated = header.units_text.as_deref().and_then(LengthUnit::parse_lenient).is_some();
    take.declared = Declared {
        unit: declaration(options.unit.is_some(), stated),
        // TRC has no axis field: Y up is the format's convention.
        up: if options.up.is_some() { Declaration::User } else { Declaration::Format },
    };
    Ok(MarkerFile { take, declared_units: header.units_text, warnings, storage: None })
}

/// Writes a take as TRC.
pub fn write(take: &MarkerTake, out: &mut impl Write, options: &WriteOptions) -> Result<(), Error> {
    let rate = take.frame_rate;
    if !(rate.is_finite() && rate > 0.0) {
        return Err(Error::Unsupported {
            format: Format::Trc,
            reason: format!("a frame rate of {rate} Hz cannot be written (TRC needs a positive DataRate)"),
        });
    }
    // TRC declares its unit but not its axes, and readers (ours, OpenSim) take it as Y
    // up: write Y up unless asked otherwise, whatever the source was.
    let conv = Conventions { unit: options.unit.unwrap_or(take.source.unit), up: options.up.unwrap_or(UpAxis::Y) };
    let markers = take.marker_count();
    let frames = take.frame_count();
    let first = take.first_frame;
    let unit = conv.unit.symbol();

    let mut buf = Vec::with_capacity(64 + markers * 40);
    writeln!(buf, "PathFileType\t4\t(X/Y/Z)")?;
    writeln!(buf, "{HEADER_KEYS}")?;
    writeln!(buf, "{rate}\t{rate}\t{frames}\t{markers}\t{unit}\t{rate}\t{first}\t{frames}")?;
    buf.extend_from_slice(b"Frame#\tTime");
    for label in &take.labels {
        // A tab or line break inside a label would shift every column after it.
        write!(buf, "\t{}\t\t", label.replace(['\t', '\r', '\n'], " "))?;
    }
    buf.extend_from_slice(b"\n\t");
    for i in 1..=markers {
        write!(buf, "\tX{i}\tY{i}\tZ{i}")?;
    }
    buf.extend_from_slice(b"\n\n");
    put(out, &buf)?;

    for frame in 0..frames {
        buf.clear();
        write!(buf, "{}\t{:.6}", u64::from(first) + frame as u64, frame as f64 / rate)?;
        for marker in 0..markers {
            let i = frame * markers + marker;
            let p = take.positions.get(i).copied().filter(|_| take.valid.get(i) == Some(&true));
            match p.map(|p| conv.from_internal(p)).filter(|p| p.is_finite()) {
                Some(p) => write!(buf, "\t{}\t{}\t{}", p.x, p.y, p.z)?,
                None => buf.extend_from_slice(b"\t\t\t"),
            }
        }
        buf.push(b'\n');
        put(out, &buf)?;
    }
    Ok(())
}

/// One line of the file, without its line break.
struct Line<'a> {
    text: &'a [u8],
    /// Byte offset of the line's first byte in the file.
    offset: usize,
    /// 1-based line number.
    number: usize,
}

/// The lines of a file, split at LF with a trailing CR dropped.
struct Lines<'a> {
    bytes: &'a [u8],
    pos: usize,
    number: usize,
}

impl<'a> Lines<'a> {
    fn new(bytes: &'a [u8]) -> Lines<'a> {
        let pos = if bytes.starts_with(b"\xEF\xBB\xBF") { 3 } else { 0 };
        Lines { bytes, pos, number: 0 }
    }
}

impl<'a> Iterator for Lines<'a> {
    type Item = Line<'a>;

    fn next(&mut self) -> Option<Line<'a>> {
        let rest = self.bytes.get(self.pos..).filter(|r| !r.is_empty())?;
        let len = rest.iter().position(|&b| b == b'\n').unwrap_or(rest.len());
        let text = &rest[..len];
        let line = Line { text: text.strip_suffix(b"\r").unwrap_or(text), offset: self.pos, number: self.number + 1 };
        self.pos += len + 1;
        self.number += 1;
        Some(line)
    }
}

/// The cells of a line with their offsets in the line, trimmed of spaces.
fn cells(text: &[u8], sep: u8) -> impl Iterator<Item = (usize, &[u8])> {
    let mut start = 0;
    text.split(move |&b| b == sep).map(move |cell| {
        let offset = start;
        start += cell.len() + 1;
        (offset, cell.trim_ascii())
    })
}

/// Text of a header cell: UTF-8 where it is, else Latin-1 byte for byte.
fn text(cell: &[u8]) -> String {
    match std::str::from_utf8(cell) {
        Ok(s) => s.to_string(),
        Err(_) => cell.iter().map(|&b| b as char).collect(),
    }
}

/// A cell shortened for an error message.
fn shown(cell: &[u8]) -> String {
    let s = text(cell);
    match s.char_indices().nth(32) {
        Some((i, _)) => format!("{}...", &s[..i]),
        None => s,
    }
}

/// What lines 2 and 3 declare.
struct Header {
    rate: f64,
    unit: LengthUnit,
    units_text: Option<String>,
    num_frames: Option<usize>,
    num_markers: Option<usize>,
    first_frame: Option<u32>,
}

impl Header {
    fn parse(keys: &Line, values: &Line, sep: u8, warnings: &mut Warnings) -> Result<Header, Error> {
        let mut rate = None;
        let mut units = None;
        let mut num_frames = None;
        let mut num_markers = None;
        let mut first_frame = None;
        // Keys and values pair up by position; keys may come in any order.
        for ((_, key), (offset, value)) in cells(keys.text, sep).zip(cells(values.text, sep)) {
            let offset = values.offset + offset;
            let slot = match key {
                b"DataRate" => &mut rate,
                b"Units" => &mut units,
                b"NumFrames" => &mut num_frames,
                b"NumMarkers" => &mut num_markers,
                b"OrigDataStartFrame" => &mut first_frame,
                _ => continue,
            };
            *slot = Some((offset, value));
        }

        let rate = match rate {
            Some((offset, value)) => match std::str::from_utf8(value).ok().and_then(|s| s.parse::<f64>().ok()) {
                Some(r) if r.is_finite() && r > 0.0 => r,
                _ => {
                    return Err(Error::parse(
                        Format::Trc,
                        offset as u64,
                        format!("DataRate `{}` is not a positive number", shown(value)),
                    ));
                }
            },
            None => {
                return Err(Error::parse(
                    Format::Trc,
                    keys.offset as u64,
                    "no data rate: the header has no DataRate value",
                ));
            }
        };

        let units_text = units.filter(|(_, v)| !v.is_empty()).map(|(offset, v)| (offset, text(v)));
        let unit = match &units_text {
            Some((offset, t)) => LengthUnit::parse_lenient(t).unwrap_or_else(|| {
                warnings.push(*offset as u64, format!("unknown Units `{t}`; assuming mm"));
                LengthUnit::Millimetre
            }),
            None => {
                warnings.push(values.offset as u64, "the header declares no Units; assuming mm");
                LengthUnit::Millimetre
            }
        };

        let mut count = |name: &str, cell: Option<(usize, &[u8])>| {
            let (offset, value) = cell?;
            let parsed = std::str::from_utf8(value).ok().and_then(|s| s.parse().ok());
            if parsed.is_none() {
                warnings.push(offset as u64, format!("{name} `{}` is not a count; ignored", shown(value)));
            }
            parsed
        };
        let num_frames = count("NumFrames", num_frames);
        let num_markers = count("NumMarkers", num_markers);
        let first_frame = count("OrigDataStartFrame", first_frame).and_then(|n| u32::try_from(n).ok());
        Ok(Header { rate, unit, units_text: units_text.map(|(_, t)| t), num_frames, num_markers, first_frame })
    }
}

/// The marker labels of line 4, one every third cell after `Frame#` and `Time`. The
/// coordinate line (`X1 Y1 Z1 ...`) may name more markers than have labels; those get
/// empty labels.
fn marker_labels(labels: &Line, coords: &Line, sep: u8, warnings: &mut Warnings) -> Vec<String> {
    let names: Vec<&[u8]> = cells(labels.text, sep).skip(2).map(|(_, c)| c).collect();
    let aligned = names.iter().enumerate().all(|(i, c)| c.is_empty() || i % 3 == 0);
    let mut out: Vec<String> = if aligned {
        names.iter().step_by(3).map(|c| text(c)).collect()
    } else {
        warnings.push(
            labels.offset as u64,
            "marker labels are not one every three columns; taking the non-empty cells in order",
        );
        names.iter().filter(|c| !c.is_empty()).map(|c| text(c)).collect()
    };
    while out.last().is_some_and(String::is_empty) {
        out.pop();
    }
    let coordinates = cells(coords.text, sep).skip(2).filter(|(_, c)| !c.is_empty()).count();
    if coordinates.div_ceil(3) > out.len() {
        out.resize(coordinates.div_ceil(3), String::new());
    }
    out
}

/// The data rows, converted to metres, Z up.
struct Rows {
    count: usize,
    first_frame: Option<u32>,
    positions: Vec<Vec3>,
    valid: Vec<bool>,
    /// Line number of the first row with values past the labelled markers.
    extra_cells_line: Option<usize>,
}

fn read_rows(
    bytes: &[u8],
    lines: Lines,
    sep: u8,
    labels: &[String],
    source: Conventions,
    declared_frames: Option<usize>,
) -> Result<Rows, Error> {
    let markers = labels.len();
    let remaining = bytes.len() - lines.pos.min(bytes.len());
    // NumFrames may lie; a position spelled out in a row takes at least three separators.
    let capacity = declared_frames.unwrap_or(0).saturating_mul(markers).min(remaining / 3);
    let limit = bytes.len().saturating_mul(MAX_POSITIONS_PER_BYTE).saturating_add(POSITION_ALLOWANCE);
    let mut rows = Rows {
        count: 0,
        first_frame: None,
        positions: Vec::with_capacity(capacity),
        valid: Vec::with_capacity(capacity),
        extra_cells_line: None,
    };
    for line in lines {
        if line.text.iter().all(|&b| b == sep || b.is_ascii_whitespace()) {
            continue;
        }
        if rows.valid.len() + markers > limit {
            return Err(Error::parse(
                Format::Trc,
                line.offset as u64,
                format!(
                    "line {}: {} rows of {markers} markers exceed what a {}-byte TRC file can hold",
                    line.number,
                    rows.count + 1,
                    bytes.len()
                ),
            ));
        }
        let mut cells = cells(line.text, sep);
        let (_, frame_cell) = cells.next().unwrap_or((0, b""));
        let frame = std::str::from_utf8(frame_cell).ok().and_then(|s| s.parse::<u32>().ok());
        let Some(frame) = frame else {
            return Err(Error::parse(
                Format::Trc,
                line.offset as u64,
                format!("line {}, column Frame#: `{}` is not a frame number", line.number, shown(frame_cell)),
            ));
        };
        rows.first_frame.get_or_insert(frame);
        cells.next(); // Time: the rate and frame numbers already say it.
        for (marker, label) in labels.iter().enumerate() {
            let mut xyz = [0.0f32; 3];
            let mut measured = true;
            for (axis, value) in xyz.iter_mut().enumerate() {
                let (offset, cell) = cells.next().unwrap_or((0, b""));
                match coordinate(cell) {
                    Ok(Some(v)) => *value = v,
                    Ok(None) => measured = false,
                    Err(()) => {
                        let column = if label.is_empty() { format!("marker {}", marker + 1) } else { label.clone() };
                        return Err(Error::parse(
                            Format::Trc,
                            (line.offset + offset) as u64,
                            format!(
                                "line {}, column {column} {}: `{}` is not a number",
                                line.number,
                                ["X", "Y", "Z"][axis],
                                shown(cell)
                            ),
                        ));
                    }
                }
            }
            if measured {
                rows.positions.push(source.to_internal(Vec3::from_array(xyz)));
            } else {
                rows.positions.push(Vec3::ZERO);
            }
            rows.valid.push(measured);
        }
        if rows.extra_cells_line.is_none() && cells.any(|(_, c)| !c.is_empty()) {
            rows.extra_cells_line = Some(line.number);
        }
        rows.count += 1;
    }
    Ok(rows)
}

/// A coordinate cell: `Ok(None)` where it is blank or not finite (`NaN`, MSVC's
/// `-nan(ind)`), `Err` where it is not a number at all.
fn coordinate(cell: &[u8]) -> Result<Option<f32>, ()> {
    if cell.is_empty() {
        return Ok(None);
    }
    match std::str::from_utf8(cell).ok().and_then(|s| s.parse::<f32>().ok()) {
        Some(v) => Ok(v.is_finite().then_some(v)),
        None if cell.to_ascii_lowercase().windows(3).any(|w| w == b"nan") => Ok(None),
        None => Err(()),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn read(text: &str) -> Result<MarkerFile, Error> {
        read_bytes(text.as_bytes(), &ReadOptions::default())
    }

    fn parse_reason(result: Result<MarkerFile, Error>) -> (Option<u64>, String) {
        match result {
            Err(Error::Parse { format: Format::Trc, offset, reason }) => (offset, reason),
            other => panic!("expected a TRC parse error, got {other:?}"),
        }
    }

    const HEADER: &str = "PathFileType\t4\t(X/Y/Z)\ttest.trc\n\
        DataRate\tCameraRate\tNumFrames\tNumMarkers\tUnits\tOrigDataRate\tOrigDataStartFrame\tOrigNumFrames\n\
        100\t100\t3\t2\tmm\t100\t1\t3\n\
        Frame#\tTime\tA\t\t\tB\t\t\n\
        \t\tX1\tY1\tZ1\tX2\tY2\tZ2\n\
        \n";

    #[test]
    fn write_then_read_keeps_the_take() {
        let labels = vec!["Male:LFWT".to_string(), "R ASIS".to_string(), "C7".to_string()];
        let mut take = MarkerTake::new(59.94, labels, 4);
        take.first_frame = 17;
        take.source = Conventions { unit: LengthUnit::Millimetre, up: UpAxis::Y };
        for f in 0..4 {
            for m in 0..3 {
                if (f + m) % 3 != 0 {
                    let p = Vec3::new(0.123_456_7 * f as f32 - 1.5, 2.0 - 0.5 * m as f32, 1e-4 * (f * m) as f32);
                    take.set_position(f, m, p);
                }
            }
        }
        let mut bytes = Vec::new();
        write(&take, &mut bytes, &WriteOptions::default()).unwrap();
        let back = read_bytes(&bytes, &ReadOptions::default()).unwrap();
        assert!(back.warnings.is_empty(), "{:?}", back.warnings);
        assert_eq!(back.declared_units.as_deref(), Some("mm"));
        let back = back.take;
        assert_eq!(back.labels, take.labels);
        assert_eq!(back.frame_rate, take.frame_rate);
        assert_eq!(back.first_frame, 17);
        assert_eq!(back.source, take.source);
        assert_eq!(back.valid, take.valid);
        for (a, b) in back.positions.iter().zip(&take.positions) {
            assert!((*a - *b).length() < 1e-6, "{a} != {b}");
        }
    }

    #[test]
    fn writes_in_the_requested_convention() {
        let mut take = MarkerTake::new(100.0, vec!["A\tB".into()], 2);
        take.set_position(0, 0, Vec3::new(1.0, 2.0, 3.0));
        let options = WriteOptions { unit: Some(LengthUnit::Metre), up: Some(UpAxis::Z), ..WriteOptions::default() };
        let mut bytes = Vec::new();
        write(&take, &mut bytes, &options).unwrap();
        let text = String::from_utf8(bytes).unwrap();
        let lines: Vec<&str> = text.lines().collect();
        assert_eq!(lines[2], "100\t100\t2\t1\tm\t100\t1\t2");
        assert_eq!(lines[3], "Frame#\tTime\tA B\t\t");
        assert_eq!(lines[6], "1\t0.000000\t1\t2\t3");
        assert_eq!(lines[7], "2\t0.010000\t\t\t");
    }

    #[test]
    fn reads_blank_missing_and_nan_cells_as_unmeasured() {
        let text = format!("{HEADER}1\t0\t1\t2\t3\t4\t5\t6\n2\t0.01\t1\t\t3\tNaN\tnan\tnan\n3\t0.02\t7\t8\t9\n");
        let file = read(&text).unwrap();
        let take = &file.take;
        assert_eq!(take.frame_count(), 3);
        assert_eq!(take.labels, ["A", "B"]);
        assert_eq!(take.valid, [true, true, false, false, true, false]);
        // Y up in millimetres: (x, y, z) is (x, -z, y) metres.
        assert!((take.position(0, 1).unwrap() - Vec3::new(0.004, -0.006, 0.005)).length() < 1e-7);
        assert!((take.position(2, 0).unwrap() - Vec3::new(0.007, -0.009, 0.008)).length() < 1e-7);
        assert_eq!(take.source, Conventions { unit: LengthUnit::Millimetre, up: UpAxis::Y });
        assert!(file.warnings.is_empty(), "{:?}", file.warnings);
    }

    #[test]
    fn reads_comma_separated_crlf_files() {
        let text = HEADER.replace('\t', ",").replace('\n', "\r\n") + "5,0,1,2,3,,,\r\n6,0.01,,,,4,5,6,\r\n";
        let take = read(&text).unwrap().take;
        assert_eq!(take.labels, ["A", "B"]);
        assert_eq!(take.first_frame, 5);
        assert_eq!(take.valid, [true, false, false, true]);
        assert!((take.position(1, 1).unwrap() - Vec3::new(0.004, -0.006, 0.005)).length() < 1e-7);
    }

    #[test]
    fn maps_header_values_by_key_and_honours_overrides() {
        let text = "PathFileType\t4\t(X/Y/Z)\n\
            Units\tNumMarkers\tDataRate\n\
            m\t1\t250\n\
            Frame#\tTime\tP\n\
            \t\tX1\tY1\tZ1\n\
            0\t0\t1\t2\t3\n";
        let file = read(text).unwrap();
        assert_eq!(file.take.frame_rate, 250.0);
        assert_eq!(file.take.first_frame, 0);
        assert!((file.take.position(0, 0).unwrap() - Vec3::new(1.0, -3.0, 2.0)).length() < 1e-6);
        let options = ReadOptions { unit: Some(LengthUnit::Millimetre), up: Some(UpAxis::Z) };
        let file = read_bytes(text.as_bytes(), &options).unwrap();
        assert_eq!(file.declared_units.as_deref(), Some("m"));
        assert!((file.take.position(0, 0).unwrap() - Vec3::new(0.001, 0.002, 0.003)).length() < 1e-7);
    }

    #[test]
    fn warns_about_counts_that_disagree_and_unknown_units() {
        let text = HEADER.replace("\tmm\t", "\tfurlongs\t") + "1\t0\t1\t2\t3\t4\t5\t6\t7\t8\t9\n";
        let file = read(&text).unwrap();
        let messages: Vec<String> = file.warnings.iter().map(|w| w.message.clone()).collect();
        assert_eq!(messages.len(), 3, "{messages:?}");
        assert!(messages[0].contains("furlongs"));
        assert!(messages[1].contains("NumFrames 3"));
        assert!(messages[2].contains("beyond the 2 labelled markers"));
        assert_eq!(file.take.source.unit, LengthUnit::Millimetre);
        assert_eq!(file.declared_units.as_deref(), Some("furlongs"));
    }

    #[test]
    fn reads_files_without_markers() {
        let text = "PathFileType\t4\t(X/Y/Z)\r\n\
            DataRate\tCameraRate\tNumFrames\tNumMarkers\tUnits\r\n\
            400.00\t400.00\t       2\t0\tmm\r\n\
            Frame#\tTime\t\r\n\
            \t\t\r\n\
            \r\n\
            1\t0.000\t\r\n\
            2\t0.002\t\r\n";
        let file = read(text).unwrap();
        assert_eq!(file.take.marker_count(), 0);
        assert_eq!(file.take.frame_count(), 2);
        assert_eq!(file.take.frame_rate, 400.0);
        assert!(file.warnings.is_empty(), "{:?}", file.warnings);
    }

    #[test]
    fn rejects_empty_and_truncated_files() {
        assert_eq!(parse_reason(read("")), (Some(0), "empty file".to_string()));
        // btk_Truncated.trc: the first two header lines only.
        let truncated = "PathFileType\t4\t(X/Y/Z)\tBTK\t\n\
            DataRate\tCameraRate\tNumFrames\tNumMarkers\tUnits\tOrigDataRate\n";
        let (offset, reason) = parse_reason(read(truncated));
        assert_eq!(offset, Some(truncated.len() as u64));
        assert!(reason.starts_with("truncated header: the file ends after 2 of the 5 header lines"), "{reason}");
        let (_, reason) = parse_reason(read("Frame#\tTime\n1\n2\n3\n4\n"));
        assert!(reason.contains("PathFileType"), "{reason}");
    }

    #[test]
    fn rejects_non_numbers_naming_line_and_column() {
        let text = format!("{HEADER}1\t0\t1\t2\t3\t4\t5\t6\n2\t0.01\t1\t2\t3\t4\tfive\t6\n");
        let (offset, reason) = parse_reason(read(&text));
        assert_eq!(reason, "line 8, column B Y: `five` is not a number");
        assert_eq!(offset, text.find("five").map(|o| o as u64));
        let text = format!("{HEADER}one\t0\n");
        let (_, reason) = parse_reason(read(&text));
        assert_eq!(reason, "line 7, column Frame#: `one` is not a frame number");
    }

    #[test]
    fn rejects_a_missing_or_bad_data_rate() {
        let (_, reason) = parse_reason(read(&HEADER.replace("DataRate\t", "Rate\t")));
        assert!(reason.starts_with("no data rate"), "{reason}");
        let text = HEADER.replace("\n100\t100", "\n0\t100");
        let (offset, reason) = parse_reason(read(&text));
        assert_eq!(reason, "DataRate `0` is not a positive number");
        assert_eq!(offset, text.find("\n0\t100").map(|o| o as u64 + 1));
    }

    #[test]
    fn rows_that_grow_faster_than_the_file_are_refused() {
        // 100k markers named on the coordinate line and rows that spell none out.
        let coords: String = (1..=100_000).map(|i| format!("\tX{i}\tY{i}\tZ{i}")).collect();
        let rows: String = (1..=200).map(|i| format!("{i}\n")).collect();
        let text = format!("PathFileType\nDataRate\n100\nFrame#\tTime\n\t{coords}\n{rows}");
        let (_, reason) = parse_reason(read(&text));
        assert!(reason.contains("exceed what a"), "{reason}");
    }
}
