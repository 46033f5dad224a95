//! C3D reader and writer against the real files in `../shared/testdata/c3d` (skipped,
//! visibly, when that folder is absent) and against synthetic takes.

use mocap_core::{Analog, AnalogChannel, Event, MarkerTake, ParamData, Vec3};
use mocap_formats::c3d::{self, Storage};
use mocap_formats::trc;
use mocap_formats::{ReadOptions, WriteOptions};
mod util;

use std::path::PathBuf;

fn testdata(dir: &str) -> Option<PathBuf> {
    util::shared(&format!("testdata/{dir}"))
}

fn read(path: &std::path::Path) -> mocap_formats::MarkerFile {
    let bytes = std::fs::read(path).unwrap();
    c3d::read_bytes(&bytes, &ReadOptions::default()).unwrap_or_else(|e| panic!("{}: {e}", path.display()))
}

fn corpus() -> Vec<PathBuf> {
    let Some(dir) = testdata("c3d") else { return Vec::new() };
    let mut files: Vec<PathBuf> = std::fs::read_dir(dir).unwrap().map(|e| e.unwrap().path()).collect();
    files.sort();
    assert!(files.len() >= 40, "expected the whole C3D corpus, found {}", files.len());
    files
}

fn point_scale(file: &mocap_formats::MarkerFile) -> f32 {
    file.take.parameters.get("POINT", "SCALE").and_then(|p| p.float()).map_or(0.0, f32::abs)
}

/// c3d.org Sample01: one trial written by one program as Intel, DEC and SGI/MIPS, each
/// in int16 and float. All six must decode to the same points and analog data.
#[test]
fn sample01_six_variants_agree() {
    let Some(dir) = testdata("c3d") else { return };
    let reference = read(&dir.join("c3dorg_s01_Eb015pr.c3d"));
    let tolerance_m = point_scale(&read(&dir.join("c3dorg_s01_Eb015pi.c3d"))) * 0.001 * 0.51;
    for variant in ["pi", "pr", "si", "sr", "vi", "vr"] {
        let file = read(&dir.join(format!("c3dorg_s01_Eb015{variant}.c3d")));
        let (a, b) = (&reference.take, &file.take);
        assert_eq!(a.labels, b.labels, "{variant}");
        assert_eq!((a.frame_count(), a.frame_rate), (b.frame_count(), b.frame_rate), "{variant}");
        assert_eq!(a.valid, b.valid, "{variant}: validity");
        let worst =
            a.positions.iter().zip(&b.positions).map(|(p, q)| (*p - *q).abs().max_element()).fold(0.0, f32::max);
        // Float files hold the int values times the scale, so the two agree to a fraction of it.
        assert!(worst <= tolerance_m, "{variant}: positions differ by {worst} m (> {tolerance_m})");
        assert_eq!(a.analog.channels.len(), b.analog.channels.len(), "{variant}");
        let worst_analog = a.analog.values.iter().zip(&b.analog.values).map(|(x, y)| (x - y).abs()).fold(0.0, f32::max);
        assert!(worst_analog < 1e-3, "{variant}: analog differs by {worst_analog}");
        assert_eq!(a.events.len(), b.events.len(), "{variant}: events");
    }
}

/// Every parameter of `before` is in `after` (the writer may add or rewrite, never drop).
fn assert_parameters_kept(before: &MarkerTake, after: &MarkerTake, name: &str) {
    for g in &before.parameters.groups {
        for p in &g.parameters {
            if g.name == "ROTATION" {
                continue; // rotation data is not carried, so its group is dropped on purpose
            }
            if g.name == "TRIAL" && p.name.starts_with("ACTUAL_") {
                continue; // rewritten only when the frame numbers need 32 bits
            }
            assert!(after.parameters.get(&g.name, &p.name).is_some(), "{name}: {}:{} was lost", g.name, p.name);
        }
    }
}

fn assert_same_take(a: &MarkerTake, b: &MarkerTake, position_tolerance: f32, name: &str) {
    assert_eq!(a.labels, b.labels, "{name}: labels");
    assert_eq!(a.frame_count(), b.frame_count(), "{name}: frames");
    assert_eq!(a.first_frame, b.first_frame, "{name}: first frame");
    assert!(
        (a.frame_rate - b.frame_rate).abs() < 1e-4 * a.frame_rate.max(1.0),
        "{name}: rate {} vs {}",
        a.frame_rate,
        b.frame_rate
    );
    assert_eq!(a.source, b.source, "{name}: conventions");
    assert_eq!(a.valid, b.valid, "{name}: validity");
    for (i, (p, q)) in a.positions.iter().zip(&b.positions).enumerate() {
        if a.valid[i] {
            let d = (*p - *q).abs().max_element();
            let tol = position_tolerance.max(p.abs().max_element() * 2e-7);
            assert!(d <= tol, "{name}: position {i} moved by {d} m: {p} vs {q}");
        }
    }
    assert_eq!(a.camera_masks.iter().map(|m| m & 0x7f).collect::<Vec<_>>(), b.camera_masks, "{name}: camera masks");
    assert_eq!(a.analog.channels.len(), b.analog.channels.len(), "{name}: analog channels");
    for (c, d) in a.analog.channels.iter().zip(&b.analog.channels) {
        assert_eq!((&c.label, &c.unit), (&d.label, &d.unit), "{name}: analog channel");
    }
    assert_eq!(a.analog.sample_count, b.analog.sample_count, "{name}: analog samples");
    assert_eq!(a.events.len(), b.events.len(), "{name}: events");
    for (e, f) in a.events.iter().zip(&b.events) {
        assert_eq!((&e.label, &e.context), (&f.label, &f.context), "{name}: event");
        assert!((e.time - f.time).abs() < 1e-4, "{name}: event time {} vs {}", e.time, f.time);
    }
}

/// Read, write as float, read again: the same take, every parameter kept, analog equal.
#[test]
fn corpus_round_trips_through_float_storage() {
    for path in corpus() {
        let name = path.file_name().unwrap().to_string_lossy().to_string();
        let Ok(first) = c3d::read_bytes(&std::fs::read(&path).unwrap(), &ReadOptions::default()) else { continue };
        let mut bytes = Vec::new();
        c3d::write(&first.take, &mut bytes, &WriteOptions::default()).unwrap_or_else(|e| panic!("{name}: {e}"));
        let second =
            c3d::read_bytes(&bytes, &ReadOptions::default()).unwrap_or_else(|e| panic!("{name}: rewritten file: {e}"));
        assert!(second.warnings.is_empty(), "{name}: our own file reads with warnings: {:?}", second.warnings);
        assert_same_take(&first.take, &second.take, 0.0, &name);
        // Residuals are stored in units of |POINT:SCALE|, which the writer may have to grow.
        let quantum = point_scale(&first).max(point_scale(&second)) * first.take.source.unit.metres() as f32;
        for (x, y) in first.take.residuals.iter().zip(&second.take.residuals) {
            assert!((x - y).abs() <= quantum * 0.51 + 1e-9, "{name}: residual {x} vs {y}");
        }
        let worst = first
            .take
            .analog
            .values
            .iter()
            .zip(&second.take.analog.values)
            .map(|(x, y)| (x - y).abs() / x.abs().max(1.0))
            .fold(0.0, f32::max);
        assert!(worst < 1e-5, "{name}: analog changed by {worst} (relative)");
        assert_parameters_kept(&first.take, &second.take, &name);
    }
}

/// Read, write as int16, read again: the same take within the new scale factor.
#[test]
fn corpus_round_trips_through_int16_storage() {
    let options = WriteOptions { c3d_storage: Storage::Int16, ..WriteOptions::default() };
    for path in corpus() {
        let name = path.file_name().unwrap().to_string_lossy().to_string();
        let Ok(first) = c3d::read_bytes(&std::fs::read(&path).unwrap(), &ReadOptions::default()) else { continue };
        let mut bytes = Vec::new();
        c3d::write(&first.take, &mut bytes, &options).unwrap_or_else(|e| panic!("{name}: {e}"));
        let second = c3d::read_bytes(&bytes, &ReadOptions::default()).unwrap();
        assert_eq!(second.storage.as_deref(), Some("intel-int16"));
        let tolerance = point_scale(&second) * second.take.source.unit.metres() as f32 * 0.51;
        assert_same_take(&first.take, &second.take, tolerance, &name);
        assert_parameters_kept(&first.take, &second.take, &name);
        // Analog values within half a step of each channel's (possibly new) scale.
        let a = &second.take.analog;
        for (c, channel) in a.channels.iter().enumerate() {
            let step = (channel.scale * a.general_scale).abs() as f64;
            for (x, y) in first.take.analog.channel(c).iter().zip(a.channel(c)) {
                let d = (*x as f64 - *y as f64).abs();
                assert!(
                    d <= step * 0.51 + 1e-6 * (*x as f64).abs(),
                    "{name}: analog {} {x} vs {y} (step {step})",
                    channel.label
                );
            }
        }
        // An int file rewritten as int keeps its scale, so its coordinates are exact.
        if first.storage.as_deref().is_some_and(|s| s.ends_with("int16")) {
            let mut again = Vec::new();
            c3d::write(&second.take, &mut again, &options).unwrap();
            assert_eq!(bytes, again, "{name}: int16 rewrite is not byte-identical");
        }
    }
}

/// C3D -> TRC -> C3D keeps the points: labels, rate, first frame, validity, positions
/// (TRC writes shortest round-trip decimals, so only unit conversion rounding remains).
#[test]
fn corpus_round_trips_through_trc() {
    for path in corpus() {
        let name = path.file_name().unwrap().to_string_lossy().to_string();
        let Ok(first) = c3d::read_bytes(&std::fs::read(&path).unwrap(), &ReadOptions::default()) else { continue };
        if first.take.frame_rate <= 0.0 {
            continue; // TRC needs a rate
        }
        let mut text = Vec::new();
        trc::write(&first.take, &mut text, &WriteOptions::default()).unwrap_or_else(|e| panic!("{name}: {e}"));
        let via_trc = trc::read_bytes(&text, &ReadOptions::default()).unwrap_or_else(|e| panic!("{name}: TRC: {e}"));
        let mut bytes = Vec::new();
        c3d::write(&via_trc.take, &mut bytes, &WriteOptions::default()).unwrap();
        let back = c3d::read_bytes(&bytes, &ReadOptions::default()).unwrap().take;
        let a = &first.take;
        assert_eq!(a.labels.iter().map(|l| l.trim()).collect::<Vec<_>>(), back.labels, "{name}: labels");
        assert_eq!((a.frame_count(), a.first_frame), (back.frame_count(), back.first_frame), "{name}");
        assert!((a.frame_rate - back.frame_rate).abs() < 1e-6 * a.frame_rate, "{name}: rate");
        assert_eq!(a.valid, back.valid, "{name}: validity");
        for (i, (p, q)) in a.positions.iter().zip(&back.positions).enumerate() {
            let d = (*p - *q).abs().max_element();
            assert!(d <= 1e-6_f32.max(p.abs().max_element() * 4e-7), "{name}: position {i}: {p} vs {q}");
        }
    }
}

fn synthetic(markers: usize, frames: usize) -> MarkerTake {
    let labels = (0..markers).map(|i| format!("Subject:M{i:03}")).collect();
    let mut take = MarkerTake::new(120.0, labels, frames);
    for f in 0..frames {
        for m in 0..markers {
            if (f * 7 + m * 3) % 11 != 0 {
                let t = f as f32 / 120.0;
                take.set_position(f, m, Vec3::new(t.sin() + m as f32 * 0.01, t.cos(), 1.0 + 0.001 * m as f32));
            }
        }
    }
    take
}

/// More than 65535 frames: the header cannot count them, TRIAL:ACTUAL_*_FIELD must.
#[test]
fn long_takes_use_trial_fields() {
    let mut take = synthetic(2, 70_000);
    take.first_frame = 10;
    let mut bytes = Vec::new();
    c3d::write(&take, &mut bytes, &WriteOptions::default()).unwrap();
    let back = c3d::read_bytes(&bytes, &ReadOptions::default()).unwrap();
    assert_eq!(back.take.frame_count(), 70_000);
    assert_eq!(back.take.first_frame, 10);
    let end = back.take.parameters.get("TRIAL", "ACTUAL_END_FIELD").unwrap();
    assert_eq!(end.data, ParamData::Int(vec![(70_009 & 0xffff) as i16, 1]));
    assert_same_take(&take, &back.take, 1e-6, "long take");
}

/// More than 255 labels and analog channels: continued in LABELS2, LABELS3...
#[test]
fn many_labels_and_channels_use_continuations() {
    let mut take = synthetic(600, 3);
    let channels = 300;
    take.analog = Analog {
        rate: 240.0,
        channels: (0..channels)
            .map(|c| AnalogChannel {
                label: format!("EMG{c}"),
                unit: "V".into(),
                scale: 0.001,
                offset: (c % 5) as f32,
                ..AnalogChannel::default()
            })
            .collect(),
        sample_count: 6,
        values: (0..channels * 6).map(|i| (i % 97) as f32 * 0.001).collect(),
        general_scale: 1.0,
    };
    take.events.push(Event {
        label: "Foot Strike".into(),
        context: "Left".into(),
        description: String::new(),
        time: 0.0125,
    });
    let mut bytes = Vec::new();
    c3d::write(&take, &mut bytes, &WriteOptions::default()).unwrap();
    let back = c3d::read_bytes(&bytes, &ReadOptions::default()).unwrap();
    assert!(back.take.parameters.get("POINT", "LABELS3").is_some());
    assert!(back.take.parameters.get("ANALOG", "LABELS2").is_some());
    assert!(back.take.parameters.get("ANALOG", "SCALE2").is_some());
    assert_same_take(&take, &back.take, 1e-6, "many labels");
    let worst = take.analog.values.iter().zip(&back.take.analog.values).map(|(x, y)| (x - y).abs()).fold(0.0, f32::max);
    assert!(worst < 1e-6, "analog changed by {worst}");
}

/// A header claiming 65535 points and frames over a tiny file must not allocate or
/// read past the end: the reader trims to the whole frames present and says so.
#[test]
fn lying_counts_are_bounded_by_the_file() {
    let take = synthetic(3, 4);
    let mut bytes = Vec::new();
    c3d::write(&take, &mut bytes, &WriteOptions::default()).unwrap();
    let honest = c3d::read_bytes(&bytes, &ReadOptions::default()).unwrap();
    assert_eq!(honest.take.frame_count(), 4);
    // Cut the last frame in half: the data starts at the block the header's word 9 names.
    let data_start = (u16::from_le_bytes([bytes[16], bytes[17]]) as usize - 1) * 512;
    let frame_bytes = 3 * 16;
    let trimmed = &bytes[..data_start + 3 * frame_bytes + frame_bytes / 2];
    let cut = c3d::read_bytes(trimmed, &ReadOptions::default()).unwrap();
    assert_eq!(cut.take.frame_count(), 3);
    assert!(cut.warnings.iter().any(|w| w.message.contains("whole frames")), "{:?}", cut.warnings);
}

#[test]
fn not_c3d_is_a_clear_error() {
    let err = c3d::read_bytes(&[0u8; 600], &ReadOptions::default()).unwrap_err().to_string();
    assert!(err.contains("at byte 1") && err.contains("not a C3D file"), "{err}");
    let err = c3d::read_bytes(b"", &ReadOptions::default()).unwrap_err().to_string();
    assert!(err.contains("0 bytes"), "{err}");
}
