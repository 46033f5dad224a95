//! Readers against hostile input, and writers against readers.
//!
//! Every C3D and TRC file under `../shared/testdata` is read truncated at evenly spaced
//! lengths and with deterministic pseudo-random byte edits; each read must return (a
//! take or an error), never panic, and any take it returns must be consistent. Then
//! proptests check that random takes survive a write and a read.
//!
//! `MOCAP_ROBUSTNESS_SCALE=N` reads N times as many variants of each file, for longer
//! soaks in a release build:
//! `MOCAP_ROBUSTNESS_SCALE=30 cargo test --release --workspace --test robustness`.

use mocap_core::{Conventions, LengthUnit, MarkerTake, UpAxis, Vec3};
use mocap_formats::{Error, MarkerFile, ReadOptions, WriteOptions, c3d, trc};
use proptest::prelude::*;
use std::cell::{Cell, RefCell};
use std::panic::{AssertUnwindSafe, catch_unwind};
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::{Mutex, Once};

type Reader = fn(&[u8], &ReadOptions) -> Result<MarkerFile, Error>;

const TRUNCATIONS: usize = 64;
const MUTATIONS: usize = 200;
/// Bytes read per file over all its variants: larger files get fewer variants, so the
/// run stays within about a minute in a debug build.
const BYTES_PER_FILE: usize = 96 << 20;
const MIN_VARIANTS: usize = 8;
/// Edits to headers and parameter sections find more than edits to sample data.
const HEAD: usize = 4096;
/// Besides the evenly spaced cuts, one every `HEAD_CUT_STEP` bytes of the first
/// `HEAD_CUTS_WITHIN`, where the header and parameter sections end mid-record.
const HEAD_CUT_STEP: usize = 256;
const HEAD_CUTS_WITHIN: usize = 16 << 10;

fn scale() -> usize {
    std::env::var("MOCAP_ROBUSTNESS_SCALE").ok().and_then(|s| s.parse().ok()).filter(|&n| n > 0).unwrap_or(1)
}

fn testdata() -> Option<PathBuf> {
    mocap_testdata::shared("testdata")
}

/// xorshift64: enough randomness for byte edits, and the same edits on every run.
struct XorShift(u64);

impl XorShift {
    /// Seeded from the file name (FNV-1a), so adding a file does not change the others' edits.
    fn seeded(name: &str) -> XorShift {
        let hash = name.bytes().fold(0xcbf2_9ce4_8422_2325u64, |h, b| (h ^ b as u64).wrapping_mul(0x100_0000_01b3));
        XorShift(hash | 1)
    }

    fn next(&mut self) -> u64 {
        self.0 ^= self.0 << 13;
        self.0 ^= self.0 >> 7;
        self.0 ^= self.0 << 17;
        self.0
    }

    fn below(&mut self, n: usize) -> usize {
        (self.next() % n as u64) as usize
    }

    fn pick<'a, T>(&mut self, items: &'a [T]) -> &'a T {
        &items[self.below(items.len())]
    }
}

/// One changed byte, with what it was so the edit can be undone.
struct Edit {
    offset: usize,
    old: u8,
    new: u8,
}

/// Applies one to four edits in place: random bytes, bit flips, boundary integers and
/// floats (C3D counts and scales), and separators and digits (TRC cells).
fn mutate(bytes: &mut [u8], rng: &mut XorShift) -> Vec<Edit> {
    const BYTES: [u8; 6] = [0x00, 0x01, 0x7f, 0x80, 0xfe, 0xff];
    const WORDS: [u16; 6] = [0x0000, 0x0001, 0x7fff, 0x8000, 0xfffe, 0xffff];
    const FLOATS: [f32; 6] = [f32::NAN, f32::INFINITY, -1.0, 0.0, 1e30, -1e-30];
    const TEXT: &[u8] = b"\t\t\n\r,.-+0123456789eEnN ";
    let mut edits = Vec::new();
    for _ in 0..1 + rng.below(4) {
        let span = if rng.below(2) == 0 { bytes.len().min(HEAD) } else { bytes.len() };
        let at = rng.below(span);
        let new: Vec<u8> = match rng.below(6) {
            0 => vec![rng.next() as u8],
            1 => vec![bytes[at] ^ (1 << rng.below(8))],
            2 => vec![*rng.pick(&BYTES)],
            3 => rng.pick(&WORDS).to_le_bytes().to_vec(),
            4 => rng.pick(&FLOATS).to_le_bytes().to_vec(),
            _ => vec![*rng.pick(TEXT)],
        };
        for (offset, new) in (at..bytes.len()).zip(new) {
            edits.push(Edit { offset, old: bytes[offset], new });
            bytes[offset] = new;
        }
    }
    edits
}

fn undo(bytes: &mut [u8], edits: &[Edit]) {
    for e in edits.iter().rev() {
        bytes[e.offset] = e.old;
    }
}

fn describe(edits: &[Edit]) -> String {
    let parts: Vec<String> = edits.iter().map(|e| format!("[{}] {:#04x}->{:#04x}", e.offset, e.old, e.new)).collect();
    parts.join(", ")
}

thread_local! {
    /// Set while this thread runs a reader under [`check`]: its panics are recorded, not printed.
    static CAPTURING: Cell<bool> = const { Cell::new(false) };
    static PANIC: RefCell<Option<String>> = const { RefCell::new(None) };
}

/// Routes panics of reads under [`check`] into `PANIC` (message and location), so
/// hundreds of them do not flood the output; other threads' panics print as usual.
fn capture_panics() {
    static ONCE: Once = Once::new();
    ONCE.call_once(|| {
        let default = std::panic::take_hook();
        std::panic::set_hook(Box::new(move |info| {
            if CAPTURING.get() {
                PANIC.set(Some(info.to_string().replace('\n', " ")));
            } else {
                default(info);
            }
        }));
    });
}

/// Reads one variant; describes the failure if the reader panicked or returned a take
/// that breaks the data model's invariants.
fn check(reader: Reader, bytes: &[u8]) -> Option<String> {
    capture_panics();
    CAPTURING.set(true);
    let result = catch_unwind(AssertUnwindSafe(|| reader(bytes, &ReadOptions::default())));
    CAPTURING.set(false);
    match result {
        Err(_) => Some(PANIC.take().unwrap_or_else(|| "panicked".into())),
        Ok(Ok(file)) => inconsistency(&file.take),
        Ok(Err(_)) => None,
    }
}

fn inconsistency(take: &MarkerTake) -> Option<String> {
    let n = take.frame_count() * take.marker_count();
    let lengths = [take.positions.len(), take.valid.len(), take.residuals.len(), take.camera_masks.len()];
    if lengths.iter().any(|&l| l != n) {
        return Some(format!(
            "take of {} frames x {} markers holds positions/valid/residuals/masks of {lengths:?}",
            take.frame_count(),
            take.marker_count()
        ));
    }
    if take.descriptions.len() != take.marker_count() {
        return Some(format!("{} descriptions for {} markers", take.descriptions.len(), take.marker_count()));
    }
    let analog = &take.analog;
    if analog.values.len() != analog.channels.len() * analog.sample_count {
        return Some(format!(
            "{} analog values for {} channels x {} samples",
            analog.values.len(),
            analog.channels.len(),
            analog.sample_count
        ));
    }
    None
}

/// Every failure of one file's variants, as `variant: what happened`.
fn check_file(path: &Path, reader: Reader) -> Vec<String> {
    let name = file_name(path);
    let mut bytes = std::fs::read(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    let len = bytes.len();
    let mut failures = Vec::new();
    let mut report = |variant: String, failure: Option<String>| {
        if let Some(failure) = failure {
            failures.push(format!("{variant}: {failure}"));
        }
    };
    report("whole file".into(), check(reader, &bytes));
    if len == 0 {
        return failures;
    }
    let fraction = (BYTES_PER_FILE as f64 / (len * (TRUNCATIONS + MUTATIONS)) as f64).min(1.0);
    let truncations = ((TRUNCATIONS as f64 * fraction) as usize).max(MIN_VARIANTS) * scale();
    let mutations = ((MUTATIONS as f64 * fraction) as usize).max(MIN_VARIANTS) * scale();
    let head_cuts = (HEAD_CUT_STEP..len.min(HEAD_CUTS_WITHIN)).step_by(HEAD_CUT_STEP);
    for cut in (0..truncations).map(|i| len * i / truncations).chain(head_cuts) {
        report(format!("truncated to {cut} of {len} bytes"), check(reader, &bytes[..cut]));
    }
    let mut rng = XorShift::seeded(&name);
    for i in 0..mutations {
        let edits = mutate(&mut bytes, &mut rng);
        let failure = check(reader, &bytes);
        report(format!("mutation {i} ({})", describe(&edits)), failure);
        undo(&mut bytes, &edits);
    }
    failures
}

#[test]
fn readers_survive_truncated_and_corrupted_files() {
    let Some(dir) = testdata() else { return };
    let mut files: Vec<(PathBuf, Reader)> = Vec::new();
    for (folder, reader) in [("c3d", c3d::read_bytes as Reader), ("trc", trc::read_bytes as Reader)] {
        let entries = std::fs::read_dir(dir.join(folder)).unwrap_or_else(|e| panic!("{folder}: {e}"));
        for entry in entries {
            let path = entry.expect("readable directory entry").path();
            if path.extension().is_some_and(|e| e.eq_ignore_ascii_case(folder)) {
                files.push((path, reader));
            }
        }
    }
    files.sort();
    assert!(!files.is_empty(), "no .c3d or .trc files under {}", dir.display());

    // Files run on every core; each read stays on one thread, so catch_unwind sees its panics.
    let next = AtomicUsize::new(0);
    let failures = Mutex::new(Vec::new());
    let threads = std::thread::available_parallelism().map_or(1, |n| n.get());
    std::thread::scope(|s| {
        for _ in 0..threads {
            s.spawn(|| {
                while let Some((path, reader)) = files.get(next.fetch_add(1, Ordering::Relaxed)) {
                    let found = check_file(path, *reader);
                    if !found.is_empty() {
                        failures.lock().unwrap_or_else(|e| e.into_inner()).push((file_name(path), found));
                    }
                }
            });
        }
    });
    let mut failures = failures.into_inner().unwrap_or_else(|e| e.into_inner());
    failures.sort();
    let report: Vec<String> = failures
        .iter()
        .map(|(name, found)| {
            let shown: Vec<&str> = found.iter().take(3).map(String::as_str).collect();
            format!("{name}: {} failed reads, first: \n  {}", found.len(), shown.join("\n  "))
        })
        .collect();
    assert!(report.is_empty(), "readers failed on {} of {} files:\n{}", report.len(), files.len(), report.join("\n"));
}

fn file_name(path: &Path) -> String {
    path.file_name().unwrap_or_default().to_string_lossy().into_owned()
}

const RATES: [f64; 8] = [30.0, 50.0, 60.0, 100.0, 120.0, 200.0, 240.0, 250.0];

/// Labels as capture software writes them: no tabs, commas or line breaks, and no
/// leading or trailing spaces (readers trim those).
fn label() -> impl Strategy<Value = String> {
    "[A-Za-z_][A-Za-z0-9_.:]{0,7}( [A-Za-z0-9_.]{1,3})?"
}

/// Takes of 1..20 markers and 1..50 frames, randomly measured, within +-5 m.
fn takes() -> impl Strategy<Value = MarkerTake> {
    (1usize..20, 1usize..50)
        .prop_flat_map(|(markers, frames)| {
            let n = markers * frames;
            (
                prop::collection::vec(label(), markers),
                prop::collection::vec(any::<bool>(), n),
                prop::collection::vec([-5.0f32..5.0, -5.0f32..5.0, -5.0f32..5.0], n),
                prop::sample::select(&RATES[..]),
                1u32..10_000,
            )
        })
        .prop_map(|(labels, valid, xyz, rate, first_frame)| {
            let frames = valid.len() / labels.len();
            let mut take = MarkerTake::new(rate, labels, frames);
            take.first_frame = first_frame;
            for (i, (v, p)) in valid.into_iter().zip(xyz).enumerate() {
                if v {
                    take.positions[i] = Vec3::from_array(p);
                    take.valid[i] = true;
                }
            }
            take
        })
}

/// Asserts that `back` is `take` with positions within `tolerance` metres per coordinate.
fn assert_same_take(back: &MarkerTake, take: &MarkerTake, tolerance: f32) -> Result<(), TestCaseError> {
    prop_assert_eq!(&back.labels, &take.labels);
    prop_assert_eq!(back.frame_rate, take.frame_rate);
    prop_assert_eq!(back.first_frame, take.first_frame);
    prop_assert_eq!(back.frame_count(), take.frame_count());
    prop_assert_eq!(&back.valid, &take.valid);
    for (i, (a, b)) in back.positions.iter().zip(&take.positions).enumerate() {
        if take.valid[i] {
            prop_assert!((*a - *b).abs().max_element() <= tolerance, "position {}: {} read back as {}", i, b, a);
        }
    }
    Ok(())
}

proptest! {
    #[test]
    fn trc_write_then_read_keeps_the_take(
        take in takes(),
        unit in prop::sample::select(&[LengthUnit::Millimetre, LengthUnit::Centimetre, LengthUnit::Metre][..]),
        up in prop::option::of(prop::sample::select(&[UpAxis::X, UpAxis::Y, UpAxis::Z][..])),
    ) {
        let mut take = take;
        take.source = Conventions { unit, up: UpAxis::Z };
        let mut bytes = Vec::new();
        trc::write(&take, &mut bytes, &WriteOptions { up, ..WriteOptions::default() }).unwrap();
        // TRC declares no axes: files are Y up unless the reader is told the axis written.
        let back = trc::read_bytes(&bytes, &ReadOptions { unit: None, up }).unwrap();
        prop_assert_eq!(back.take.source, Conventions { unit, up: up.unwrap_or(UpAxis::Y) });
        assert_same_take(&back.take, &take, 1e-5)?;
    }

    #[test]
    fn c3d_float_write_then_read_keeps_the_take(take in takes()) {
        let mut bytes = Vec::new();
        c3d::write(&take, &mut bytes, &WriteOptions::default()).unwrap();
        let back = c3d::read_bytes(&bytes, &ReadOptions::default()).unwrap();
        assert_same_take(&back.take, &take, 1e-5)?;
    }

    #[test]
    fn c3d_int16_write_then_read_keeps_the_take(take in takes()) {
        let options = WriteOptions { c3d_storage: c3d::Storage::Int16, ..WriteOptions::default() };
        let mut bytes = Vec::new();
        c3d::write(&take, &mut bytes, &options).unwrap();
        let back = c3d::read_bytes(&bytes, &ReadOptions::default()).unwrap();
        // Within 0.1 mm: int16 steps over +-5 m are about 0.15 mm.
        assert_same_take(&back.take, &take, 1e-4)?;
    }
}
