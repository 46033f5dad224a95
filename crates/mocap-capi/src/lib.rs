/*!
The C ABI of the mocap toolkit: load a marker take, solve it with the model `mocap solve`
uses, read the skeleton animation back as flat `float` arrays, or save it in any format the
library writes. Maya, MotionBuilder and Blender plugins load the `cdylib` through ctypes;
C and C++ hosts can link the `staticlib`. The header `include/mocap.h` is generated from
this file by cbindgen (`tests/header.rs` fails when the committed copy is stale).

Every function here is a thin shim over the library calls the CLI makes: reading with
`mocap_formats::read_markers`, solving with
[`mocap_solver::capture::Model::solve_capture`] (whatever solver
[`SolverKind::DEFAULT`] names), writing with `mocap_formats::write` and
`mocap_formats::write_markers`. There is no solver logic in this crate, so a new solver
behind that call reaches every plugin unchanged.

# Conventions
- Lengths in metres, Z up, right-handed; time in seconds; quaternions `x y z w`.
- Arrays are `float` (f32), frame-major (`[frame][joint][xyz]`), allocated by the caller
  with the sizes the count functions give.
- Functions that can fail return a [`MocapStatus`] (0 is [`MocapStatus::Ok`]) and, on
  failure, leave a message for [`mocap_last_error`] on the calling thread. Out-pointers
  are set to NULL first, so they are NULL after any failure.
- Every pointer argument is checked for NULL; no panic crosses the boundary (a panic is
  caught and reported as [`MocapStatus::Panic`]).
- Handles are opaque and owned by the caller until passed to their `_free` function.
  A [`MocapSolver`] may be used from several threads at once; a [`MocapTake`] and a
  [`MocapResult`] are immutable after creation and may be read from several threads too.

# Example
```
use mocap_capi::*;
use std::ffi::CStr;
use std::ptr;

let mut take = ptr::null_mut();
let status = unsafe { mocap_take_load(c"/no/such/take.c3d".as_ptr(), &mut take) };
assert_eq!(status, MocapStatus::Io);
assert!(take.is_null());
let message = unsafe { CStr::from_ptr(mocap_last_error()) }.to_str().unwrap();
assert!(message.contains("/no/such/take.c3d"), "{message}");
```
*/
#![deny(missing_docs)]

use mocap_core::{LengthUnit, MarkerTake, Motion, Skeleton};
use mocap_formats::{Format, ReadOptions, WriteOptions};
use mocap_solver::capture::{FLAG_RESIDUAL, Model, SolveOptions, SolverKind};
use mocap_solver::inference::ModelError;
use std::cell::RefCell;
use std::ffi::{CStr, CString, c_char};
use std::panic::{AssertUnwindSafe, catch_unwind};
use std::path::PathBuf;
use std::ptr;
use std::sync::Arc;

/// What a call did: 0 on success, a failure kind otherwise (the message is in
/// `mocap_last_error()`).
#[repr(C)]
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum MocapStatus {
    /// Success.
    Ok = 0,
    /// A required pointer argument was NULL.
    NullPointer = 1,
    /// An argument is out of its domain (a non-UTF-8 string, a frame rate <= 0, an
    /// unknown file extension, an index past the end, a count too large).
    InvalidArgument = 2,
    /// A file could not be read or written.
    Io = 3,
    /// A file is not a valid or supported file of its format.
    Format = 4,
    /// The model folder does not hold a model that loads.
    Model = 5,
    /// The take does not fit the model (too few of its markers, no frames).
    Incompatible = 6,
    /// An internal error (a caught panic): please report it.
    Panic = 7,
}

/// The length unit of a file's coordinates, to override what the file declares.
#[repr(C)]
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum MocapUnit {
    /// Whatever the file declares (or the format's default).
    Auto = 0,
    /// Millimetres.
    Millimetre = 1,
    /// Centimetres.
    Centimetre = 2,
    /// Metres.
    Metre = 3,
    /// Inches.
    Inch = 4,
}

/// A marker take: labelled 3D trajectories at one frame rate. Create it with
/// `mocap_take_load` or `mocap_take_from_arrays`; free it with `mocap_take_free`.
pub struct MocapTake {
    take: Arc<MarkerTake>,
    labels: Vec<CString>,
}

/// A loaded solver model. Create it with `mocap_solver_new`; free it with
/// `mocap_solver_free`. It may be used from several threads at once.
pub struct MocapSolver {
    model: Model,
}

/// A skeleton animation (a solve, or a file loaded with `mocap_result_load`) with its
/// clean markers. Free it with `mocap_result_free`.
pub struct MocapResult {
    skeleton: Skeleton,
    motion: Motion,
    clean_markers: MarkerTake,
    /// The solved take, written beside the animation into FBX/glTF as `mocap solve` does.
    input: Option<Arc<MarkerTake>>,
    /// The suit solved and a sentence on its choice (empty for loaded results).
    suit: Vec<CString>,
    joint_names: Vec<CString>,
    marker_labels: Vec<CString>,
    warnings: Vec<CString>,
    /// Per frame, the mean distance of the solved markers from the captured ones (metres;
    /// NaN where none was captured, and for results loaded from files).
    frame_residuals: Vec<f32>,
    /// Runs of frames (first, last; from 0) whose mean residual is over `FLAG_RESIDUAL`.
    flagged: Vec<(usize, usize)>,
}

// Plugins share one solver between threads (a DCC's UI and worker threads).
const _: () = {
    const fn send_sync<T: Send + Sync>() {}
    send_sync::<MocapSolver>();
    send_sync::<MocapTake>();
    send_sync::<MocapResult>();
};

thread_local! {
    static LAST_ERROR: RefCell<CString> = RefCell::new(CString::default());
}

/// A failure on its way to the caller.
struct Failure {
    status: MocapStatus,
    message: String,
}

impl Failure {
    fn new(status: MocapStatus, message: impl Into<String>) -> Failure {
        Failure { status, message: message.into() }
    }
}

fn set_last_error(message: &str) {
    let c = CString::new(message.replace('\0', " ")).unwrap_or_default();
    LAST_ERROR.with(|e| *e.borrow_mut() = c);
}

fn panic_message(payload: &(dyn std::any::Any + Send)) -> String {
    let text = payload
        .downcast_ref::<&str>()
        .map(|s| s.to_string())
        .or_else(|| payload.downcast_ref::<String>().cloned())
        .unwrap_or_else(|| "unknown panic".to_string());
    format!("internal error (please report it): {text}")
}

/// Runs one entry point: its failure or panic becomes a status and a message.
fn status(f: impl FnOnce() -> Result<(), Failure>) -> MocapStatus {
    match catch_unwind(AssertUnwindSafe(f)) {
        Ok(Ok(())) => MocapStatus::Ok,
        Ok(Err(failure)) => {
            set_last_error(&failure.message);
            failure.status
        }
        Err(payload) => {
            set_last_error(&panic_message(payload.as_ref()));
            MocapStatus::Panic
        }
    }
}

/// Runs one value-returning entry point: on failure or panic it returns `fallback`.
fn value<T>(fallback: T, f: impl FnOnce() -> Result<T, Failure>) -> T {
    match catch_unwind(AssertUnwindSafe(f)) {
        Ok(Ok(v)) => v,
        Ok(Err(failure)) => {
            set_last_error(&failure.message);
            fallback
        }
        Err(payload) => {
            set_last_error(&panic_message(payload.as_ref()));
            fallback
        }
    }
}

fn null(what: &str) -> Failure {
    Failure::new(MocapStatus::NullPointer, format!("{what} is NULL"))
}

/// # Safety
/// `p` is NULL or points to a live `T`.
unsafe fn handle<'a, T>(p: *const T, what: &str) -> Result<&'a T, Failure> {
    // SAFETY: the caller passes NULL or a live handle.
    unsafe { p.as_ref() }.ok_or_else(|| null(what))
}

/// Clears an out-pointer (NULL is an error).
///
/// # Safety
/// `out` is NULL or valid for a pointer write.
unsafe fn clear_out<T>(out: *mut *mut T, what: &str) -> Result<(), Failure> {
    if out.is_null() {
        return Err(null(what));
    }
    // SAFETY: checked non-NULL; the caller passes writable storage.
    unsafe { *out = ptr::null_mut() };
    Ok(())
}

/// # Safety
/// `p` is NULL or a NUL-terminated string.
unsafe fn string_arg<'a>(p: *const c_char, what: &str) -> Result<&'a str, Failure> {
    if p.is_null() {
        return Err(null(what));
    }
    // SAFETY: checked non-NULL; the caller passes a NUL-terminated string.
    unsafe { CStr::from_ptr(p) }
        .to_str()
        .map_err(|_| Failure::new(MocapStatus::InvalidArgument, format!("{what} is not UTF-8")))
}

/// # Safety
/// `p` is NULL or a NUL-terminated string.
unsafe fn path_arg(p: *const c_char, what: &str) -> Result<PathBuf, Failure> {
    // SAFETY: forwarded.
    Ok(PathBuf::from(unsafe { string_arg(p, what) }?))
}

/// The caller's output array of `len` floats.
///
/// # Safety
/// `out` is NULL or valid for `len` float writes.
unsafe fn out_floats<'a>(out: *mut f32, len: usize, what: &str) -> Result<&'a mut [f32], Failure> {
    if out.is_null() {
        return Err(null(what));
    }
    // SAFETY: checked non-NULL; the caller allocates `len` floats (the documented size).
    Ok(unsafe { std::slice::from_raw_parts_mut(out, len) })
}

fn index_check(index: usize, count: usize, what: &str) -> Result<(), Failure> {
    if index < count {
        Ok(())
    } else {
        Err(Failure::new(MocapStatus::InvalidArgument, format!("{what} {index} is out of range (count {count})")))
    }
}

fn c_strings<'a>(items: impl IntoIterator<Item = &'a String>) -> Vec<CString> {
    items.into_iter().map(|s| CString::new(s.replace('\0', " ")).unwrap_or_default()).collect()
}

fn format_failure(path: &std::path::Path, e: mocap_formats::Error) -> Failure {
    let status = match e {
        mocap_formats::Error::Io { .. } => MocapStatus::Io,
        _ => MocapStatus::Format,
    };
    let text = e.to_string();
    let shown = path.display().to_string();
    Failure::new(status, if text.contains(&shown) { text } else { format!("{shown}: {text}") })
}

fn model_failure(e: ModelError) -> Failure {
    let status = match e {
        ModelError::Io { .. } => MocapStatus::Io,
        ModelError::Incompatible(_) => MocapStatus::Incompatible,
        _ => MocapStatus::Model,
    };
    Failure::new(status, e.to_string())
}

fn new_take(take: MarkerTake) -> MocapTake {
    let labels = c_strings(&take.labels);
    MocapTake { take: Arc::new(take), labels }
}

fn into_out<T>(out: *mut *mut T, v: T) {
    // SAFETY: every caller checked `out` with clear_out first.
    unsafe { *out = Box::into_raw(Box::new(v)) };
}

/// The library version (`"0.1.0"`): a static string, never freed.
#[unsafe(no_mangle)]
pub extern "C" fn mocap_version() -> *const c_char {
    concat!(env!("CARGO_PKG_VERSION"), "\0").as_ptr().cast()
}

/// The message of the most recent failure on the calling thread (an empty string if there
/// was none). Never NULL. Owned by the library: valid until the next failing call on the
/// same thread; copy it to keep it.
#[unsafe(no_mangle)]
pub extern "C" fn mocap_last_error() -> *const c_char {
    LAST_ERROR.with(|e| e.borrow().as_ptr())
}

/// Loads a marker take from a C3D or TRC file (format by content and extension), in the
/// units the file declares. On success `*out_take` is a new take to free with
/// `mocap_take_free`.
///
/// # Safety
/// `path` is NULL or a NUL-terminated UTF-8 string; `out_take` is NULL or writable.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn mocap_take_load(path: *const c_char, out_take: *mut *mut MocapTake) -> MocapStatus {
    // SAFETY: forwarded with the same contract.
    unsafe { mocap_take_load_with_unit(path, MocapUnit::Auto, out_take) }
}

/// As `mocap_take_load`, with the file's length unit given (`MOCAP_UNIT_AUTO`: as the
/// file declares).
///
/// # Safety
/// As `mocap_take_load`; `unit` is one of the `MocapUnit` values.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn mocap_take_load_with_unit(
    path: *const c_char,
    unit: MocapUnit,
    out_take: *mut *mut MocapTake,
) -> MocapStatus {
    status(|| {
        // SAFETY: the caller's contract.
        unsafe { clear_out(out_take, "out_take") }?;
        // SAFETY: the caller's contract.
        let path = unsafe { path_arg(path, "path") }?;
        let unit = match unit {
            MocapUnit::Auto => None,
            MocapUnit::Millimetre => Some(LengthUnit::Millimetre),
            MocapUnit::Centimetre => Some(LengthUnit::Centimetre),
            MocapUnit::Metre => Some(LengthUnit::Metre),
            MocapUnit::Inch => Some(LengthUnit::Inch),
        };
        let options = ReadOptions { unit, ..ReadOptions::default() };
        let file = mocap_formats::read_markers(&path, &options).map_err(|e| format_failure(&path, e))?;
        into_out(out_take, new_take(file.take));
        Ok(())
    })
}

/// Builds a take from arrays. `xyz` holds `frames * markers * 3` floats (frame-major,
/// metres, Z up); `valid` holds `frames * markers` bytes (non-zero: measured) or is NULL,
/// in which case a position is measured where its three coordinates are finite (NaN marks
/// a gap). `labels` holds `markers` NUL-terminated UTF-8 strings. Both arrays are copied.
/// `xyz` may be NULL only when `frames * markers` is 0. On success `*out_take` is a new
/// take to free with `mocap_take_free`.
///
/// # Safety
/// The arrays are NULL or hold the sizes above; `out_take` is NULL or writable.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn mocap_take_from_arrays(
    frames: usize,
    markers: usize,
    xyz: *const f32,
    valid: *const u8,
    labels: *const *const c_char,
    frame_rate: f64,
    out_take: *mut *mut MocapTake,
) -> MocapStatus {
    status(|| {
        // SAFETY: the caller's contract.
        unsafe { clear_out(out_take, "out_take") }?;
        let too_large =
            || Failure::new(MocapStatus::InvalidArgument, format!("{frames} frames x {markers} markers is too large"));
        let n = frames.checked_mul(markers).ok_or_else(too_large)?;
        if n.checked_mul(3 * size_of::<f32>()).is_none_or(|b| b > isize::MAX as usize) {
            return Err(too_large());
        }
        if labels.is_null() && markers > 0 {
            return Err(null("labels"));
        }
        let mut names = Vec::with_capacity(markers);
        for m in 0..markers {
            // SAFETY: `labels` holds `markers` pointers (the caller's contract).
            let label = unsafe { *labels.add(m) };
            // SAFETY: each is NULL or NUL-terminated.
            names.push(unsafe { string_arg(label, &format!("labels[{m}]")) }?.to_string());
        }
        if xyz.is_null() && n > 0 {
            return Err(null("xyz"));
        }
        // SAFETY: non-NULL, `n * 3` floats (the caller's contract).
        let xyz = if n > 0 { unsafe { std::slice::from_raw_parts(xyz, n * 3) } } else { &[] };
        // SAFETY: NULL or `n` bytes (the caller's contract).
        let valid: Option<Vec<bool>> = (!valid.is_null())
            .then(|| unsafe { std::slice::from_raw_parts(valid, n) }.iter().map(|&v| v != 0).collect());
        let take = MarkerTake::from_flat(frame_rate, names, frames, xyz, valid.as_deref())
            .map_err(|e| Failure::new(MocapStatus::InvalidArgument, e))?;
        into_out(out_take, new_take(take));
        Ok(())
    })
}

/// Number of frames of a take (0 if `take` is NULL).
///
/// # Safety
/// `take` is NULL or a live take.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn mocap_take_frame_count(take: *const MocapTake) -> usize {
    // SAFETY: the caller's contract.
    value(0, || Ok(unsafe { handle(take, "take") }?.take.frames))
}

/// Number of markers of a take (0 if `take` is NULL).
///
/// # Safety
/// `take` is NULL or a live take.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn mocap_take_marker_count(take: *const MocapTake) -> usize {
    // SAFETY: the caller's contract.
    value(0, || Ok(unsafe { handle(take, "take") }?.take.labels.len()))
}

/// Frames per second of a take (0 if `take` is NULL).
///
/// # Safety
/// `take` is NULL or a live take.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn mocap_take_frame_rate(take: *const MocapTake) -> f64 {
    // SAFETY: the caller's contract.
    value(0.0, || Ok(unsafe { handle(take, "take") }?.take.frame_rate))
}

/// The file's number of the take's first frame (C3D counts from 1; 0 if `take` is NULL).
///
/// # Safety
/// `take` is NULL or a live take.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn mocap_take_first_frame(take: *const MocapTake) -> u32 {
    // SAFETY: the caller's contract.
    value(0, || Ok(unsafe { handle(take, "take") }?.take.first_frame))
}

/// The label of marker `index` (with any `Subject:` prefix), or NULL on a NULL take or an
/// index out of range. Owned by the take: valid until `mocap_take_free`.
///
/// # Safety
/// `take` is NULL or a live take.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn mocap_take_marker_label(take: *const MocapTake, index: usize) -> *const c_char {
    value(ptr::null(), || {
        // SAFETY: the caller's contract.
        let take = unsafe { handle(take, "take") }?;
        index_check(index, take.labels.len(), "marker")?;
        Ok(take.labels[index].as_ptr())
    })
}

/// Copies the take's positions into `out_xyz` (`frames * markers * 3` floats; NaN where a
/// marker was not measured) and, if `out_valid` is not NULL, its validity into `out_valid`
/// (`frames * markers` bytes, 1 measured, 0 not).
///
/// # Safety
/// `take` is NULL or live; the out arrays are NULL or hold the sizes above.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn mocap_take_positions(
    take: *const MocapTake,
    out_xyz: *mut f32,
    out_valid: *mut u8,
) -> MocapStatus {
    status(|| {
        // SAFETY: the caller's contract.
        let take = &unsafe { handle(take, "take") }?.take;
        let n = take.positions.len();
        // SAFETY: the caller's contract.
        let out = unsafe { out_floats(out_xyz, n * 3, "out_xyz") }?;
        for (i, (p, &v)) in take.positions.iter().zip(&take.valid).enumerate() {
            let p = if v { p.to_array() } else { [f32::NAN; 3] };
            out[3 * i..3 * i + 3].copy_from_slice(&p);
        }
        if !out_valid.is_null() {
            // SAFETY: non-NULL, `n` bytes (the caller's contract).
            let valid = unsafe { std::slice::from_raw_parts_mut(out_valid, n) };
            for (o, &v) in valid.iter_mut().zip(&take.valid) {
                *o = u8::from(v);
            }
        }
        Ok(())
    })
}

/// Saves a take as C3D or TRC (by extension), in the unit and axes it was read in (takes
/// from arrays: millimetres, Z up).
///
/// # Safety
/// `take` is NULL or live; `path` is NULL or a NUL-terminated UTF-8 string.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn mocap_take_save(take: *const MocapTake, path: *const c_char) -> MocapStatus {
    status(|| {
        // SAFETY: the caller's contract.
        let take = &unsafe { handle(take, "take") }?.take;
        // SAFETY: the caller's contract.
        let path = unsafe { path_arg(path, "path") }?;
        if !Format::from_path(&path).is_some_and(Format::is_marker_format) {
            return Err(Failure::new(
                MocapStatus::InvalidArgument,
                format!("{}: takes are saved as .c3d or .trc", path.display()),
            ));
        }
        mocap_formats::write_markers(take, &path, &WriteOptions::default())
            .map(|_warnings| ())
            .map_err(|e| format_failure(&path, e))
    })
}

/// Frees a take (NULL is ignored). Results solved from it stay valid.
///
/// # Safety
/// `take` is NULL or a live take not used afterwards.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn mocap_take_free(take: *mut MocapTake) {
    if !take.is_null() {
        // SAFETY: made by Box::into_raw in this crate; freed once (the caller's contract).
        let _ = catch_unwind(AssertUnwindSafe(|| drop(unsafe { Box::from_raw(take) })));
    }
}

/// Loads a solver: the model folder `model_path` (a `mocap train --out` folder, whose
/// `model.json` says which solver it is), or, if `model_path` is NULL, the model shipped in
/// the library (the solver `mocap solve` uses by default). On success `*out_solver` is a new
/// solver to free with `mocap_solver_free`; it may be shared between threads.
///
/// # Safety
/// `model_path` is NULL or a NUL-terminated UTF-8 string; `out_solver` is NULL or writable.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn mocap_solver_new(model_path: *const c_char, out_solver: *mut *mut MocapSolver) -> MocapStatus {
    status(|| {
        // SAFETY: the caller's contract.
        unsafe { clear_out(out_solver, "out_solver") }?;
        let model = if model_path.is_null() {
            Model::embedded(SolverKind::DEFAULT).map_err(model_failure)?
        } else {
            // SAFETY: the caller's contract.
            let dir = unsafe { path_arg(model_path, "model_path") }?;
            Model::load(&dir).map_err(model_failure)?
        };
        into_out(out_solver, MocapSolver { model });
        Ok(())
    })
}

/// The solver's name (`"holden"`, `"mocap-solver"`): a static string, never freed; NULL
/// if `solver` is NULL.
///
/// # Safety
/// `solver` is NULL or a live solver.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn mocap_solver_name(solver: *const MocapSolver) -> *const c_char {
    value(ptr::null(), || {
        // SAFETY: the caller's contract.
        let solver = unsafe { handle(solver, "solver") }?;
        Ok(match solver.model.kind() {
            SolverKind::MocapSolver => c"mocap-solver".as_ptr(),
            SolverKind::Holden => c"holden".as_ptr(),
        })
    })
}

/// Frees a solver (NULL is ignored). Results it made stay valid.
///
/// # Safety
/// `solver` is NULL or a live solver that no thread uses any more.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn mocap_solver_free(solver: *mut MocapSolver) {
    if !solver.is_null() {
        // SAFETY: made by Box::into_raw in this crate; freed once (the caller's contract).
        let _ = catch_unwind(AssertUnwindSafe(|| drop(unsafe { Box::from_raw(solver) })));
    }
}

/// Solves a take with the solver's default options, exactly as `mocap solve` does: the
/// shipped suit whose markers the take's labels name most is chosen (a `Subject:` prefix is
/// ignored; `mocap_result_suit` says which), and a suit with a shipped model of its own
/// (OptiTrack, Motion Analysis, the Vicon production suit) is solved by that model; the result covers every frame of
/// the take at its rate. Fails with `MOCAP_STATUS_INCOMPATIBLE` when no suit fills enough of the
/// model's inputs. On success `*out_result` is a new result to free with
/// `mocap_result_free`. Thread-safe: several threads may solve with one solver at once.
///
/// # Safety
/// `solver` and `take` are NULL or live; `out_result` is NULL or writable.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn mocap_solve(
    solver: *const MocapSolver,
    take: *const MocapTake,
    out_result: *mut *mut MocapResult,
) -> MocapStatus {
    // SAFETY: the caller's contract.
    unsafe { mocap_solve_as(solver, take, ptr::null(), out_result) }
}

/// `mocap_solve` with the suit given: `suit` is a shipped suit's name (`cmu41`,
/// `plug-in-gait`, `production53`...) or the path of a suit JSON file, as `mocap solve
/// --markerset`; NULL chooses as `mocap_solve` does.
///
/// # Safety
/// `solver` and `take` are NULL or live; `suit` is NULL or a NUL-terminated UTF-8 string;
/// `out_result` is NULL or writable.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn mocap_solve_as(
    solver: *const MocapSolver,
    take: *const MocapTake,
    suit: *const c_char,
    out_result: *mut *mut MocapResult,
) -> MocapStatus {
    status(|| {
        // SAFETY: the caller's contract.
        unsafe { clear_out(out_result, "out_result") }?;
        // SAFETY: the caller's contract.
        let solver = unsafe { handle(solver, "solver") }?;
        // SAFETY: the caller's contract.
        let take = unsafe { handle(take, "take") }?;
        let suit = if suit.is_null() {
            None
        } else {
            // SAFETY: the caller's contract.
            let name = unsafe { string_arg(suit, "suit") }?;
            Some(mocap_solver::io::read_suit(name).map_err(model_failure)?)
        };
        let options = SolveOptions { suit, ..SolveOptions::default() };
        let solved = solver.model.solve_capture(&take.take, &options).map_err(model_failure)?;
        let residuals = solved.residuals(&*take.take).map_err(model_failure)?;
        let flagged = residuals.frames_over(FLAG_RESIDUAL);
        let mut warnings = solved.warnings();
        if !flagged.is_empty() {
            warnings.push(residuals.summary());
        }
        let clean = solved.clean_markers(&*take.take).map_err(model_failure)?;
        let result = MocapResult {
            suit: c_strings([&solved.suit.name, &solved.suit.summary()]),
            joint_names: c_strings(solved.skeleton.joints.iter().map(|j| &j.name)),
            marker_labels: c_strings(&clean.take.labels),
            warnings: c_strings(&warnings),
            frame_residuals: residuals.per_frame,
            flagged,
            skeleton: solved.skeleton,
            motion: solved.motion,
            clean_markers: clean.take,
            input: Some(match &solved.assumed {
                Some(a) => Arc::new(take.take.assumed(a)),
                None => Arc::clone(&take.take),
            }),
        };
        into_out(out_result, result);
        Ok(())
    })
}

/// Loads an animation file (BVH, FBX, glTF/GLB) as a result, for comparing or converting
/// with the same accessors; its markers, if the file has any, are the clean markers. On
/// success `*out_result` is a new result to free with `mocap_result_free`.
///
/// # Safety
/// `path` is NULL or a NUL-terminated UTF-8 string; `out_result` is NULL or writable.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn mocap_result_load(path: *const c_char, out_result: *mut *mut MocapResult) -> MocapStatus {
    status(|| {
        // SAFETY: the caller's contract.
        unsafe { clear_out(out_result, "out_result") }?;
        // SAFETY: the caller's contract.
        let path = unsafe { path_arg(path, "path") }?;
        let file =
            mocap_formats::read_skeletal(&path, &ReadOptions::default()).map_err(|e| format_failure(&path, e))?;
        let frames = file.motion.frame_count();
        let markers = file.markers.unwrap_or_else(|| MarkerTake::new(file.motion.frame_rate, Vec::new(), frames));
        let result = MocapResult {
            suit: Vec::new(),
            joint_names: c_strings(file.skeleton.joints.iter().map(|j| &j.name)),
            marker_labels: c_strings(&markers.labels),
            warnings: c_strings(file.warnings.iter().map(|w| w.to_string()).collect::<Vec<_>>().iter()),
            frame_residuals: vec![f32::NAN; frames],
            flagged: Vec::new(),
            skeleton: file.skeleton,
            motion: file.motion,
            clean_markers: markers,
            input: None,
        };
        into_out(out_result, result);
        Ok(())
    })
}

/// Carries a result's animation onto a character given as a DCC holds it, as `mocap
/// solve --onto` does: `joint_count` joints with their `names`, `parents` (index, -1 for a
/// root; parents before children), `rest_translations` (`joint_count * 3` floats: each
/// joint's rest translation in its parent's rest frame, metres, Z up) and
/// `rest_rotations` (`joint_count * 4`: each joint's rest rotation relative to its parent,
/// `x y z w`: a joint orient, a bone's rest matrix). Bones are found by name (HumanIK,
/// Mixamo, Unreal, Rigify, Character Creator, Daz, Biped, Acclaim, SMPL); `map_json`
/// (NULL for none) is a JSON object from joint names to body24 parts for the rest, e.g.
/// `{"leg_joint_L_1": "left_hip"}`. `pin_feet` non-zero pins the character's feet where
/// the source's stand. On success `*out_result` is a new result on the character's
/// skeleton, joints in the order given: its `mocap_result_local_rotations` are each
/// joint's full local rotation in the character's own frames (rest rotation included; a
/// joint with nothing to follow keeps exactly its rest rotation), its
/// `mocap_result_local_translations` the rest translations but the root's, which
/// travels (the pelvis, or a root bone above it that carries it); the markers, residuals
/// and suit are the source result's. Fails with
/// `MOCAP_STATUS_INCOMPATIBLE` (the message names the joints found and the parts missing)
/// when the character's limbs cannot be told.
///
/// # Safety
/// `result` is NULL or live; `names` is NULL or holds `joint_count` NUL-terminated
/// strings; `parents`, `rest_translations` and `rest_rotations` are NULL or hold the
/// sizes above; `map_json` is NULL or a NUL-terminated string; `out_result` is NULL or
/// writable.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn mocap_result_retarget(
    result: *const MocapResult,
    joint_count: usize,
    names: *const *const c_char,
    parents: *const i32,
    rest_translations: *const f32,
    rest_rotations: *const f32,
    map_json: *const c_char,
    pin_feet: i32,
    out_result: *mut *mut MocapResult,
) -> MocapStatus {
    status(|| {
        // SAFETY: the caller's contract.
        unsafe { clear_out(out_result, "out_result") }?;
        // SAFETY: the caller's contract.
        let r = unsafe { result_ref(result) }?;
        if names.is_null() || parents.is_null() || rest_translations.is_null() || rest_rotations.is_null() {
            return Err(null("names, parents, rest_translations or rest_rotations"));
        }
        if joint_count == 0 || joint_count > 1 << 16 {
            return Err(Failure::new(
                MocapStatus::InvalidArgument,
                format!("joint_count {joint_count} is not 1 to 65536"),
            ));
        }
        // SAFETY: the caller passes arrays of the documented sizes.
        let (names, parents, translations, rotations) = unsafe {
            (
                std::slice::from_raw_parts(names, joint_count),
                std::slice::from_raw_parts(parents, joint_count),
                std::slice::from_raw_parts(rest_translations, joint_count * 3),
                std::slice::from_raw_parts(rest_rotations, joint_count * 4),
            )
        };
        let mut joints = Vec::with_capacity(joint_count);
        for (j, &name) in names.iter().enumerate() {
            // SAFETY: the caller's contract.
            let name = unsafe { string_arg(name, "a joint name") }?.to_string();
            let parent = match parents[j] {
                -1 => None,
                p if p >= 0 && (p as usize) < j => Some(p as usize),
                p => {
                    return Err(Failure::new(
                        MocapStatus::InvalidArgument,
                        format!(
                            "joint {j} (`{name}`) has parent {p}: parents come before their children, -1 for a root"
                        ),
                    ));
                }
            };
            let t = &translations[3 * j..3 * j + 3];
            joints.push(mocap_core::Joint { name, parent, offset: glam::Vec3::new(t[0], t[1], t[2]), end_site: None });
        }
        let target = Skeleton { joints };
        let rest: Vec<glam::Quat> =
            rotations.chunks_exact(4).map(|q| glam::Quat::from_xyzw(q[0], q[1], q[2], q[3])).collect();
        let target_map = if map_json.is_null() {
            Default::default()
        } else {
            // SAFETY: the caller's contract.
            let text = unsafe { string_arg(map_json, "map_json") }?;
            serde_json::from_str(text).map_err(|e| {
                Failure::new(
                    MocapStatus::InvalidArgument,
                    format!("map_json is not a JSON object from joint names to body24 parts: {e}"),
                )
            })?
        };
        let options = mocap_retarget::Options { target_map, pin_feet: pin_feet != 0, ..Default::default() };
        let (motion, out) = mocap_retarget::retarget_framed(&r.skeleton, &r.motion, &target, &rest, &options)
            .map_err(|e| Failure::new(MocapStatus::Incompatible, e.to_string()))?;
        let mut warnings: Vec<CString> = r.warnings.clone();
        if !out.unmapped.is_empty() {
            warnings.extend(c_strings([&format!(
                "{} joints keep their rest pose (nothing to follow): {}",
                out.unmapped.len(),
                out.unmapped.join(", ")
            )]));
        }
        let retargeted = MocapResult {
            suit: r.suit.clone(),
            joint_names: c_strings(target.joints.iter().map(|j| &j.name)),
            marker_labels: r.marker_labels.clone(),
            warnings,
            frame_residuals: r.frame_residuals.clone(),
            flagged: r.flagged.clone(),
            skeleton: target,
            motion,
            clean_markers: r.clean_markers.clone(),
            input: r.input.clone(),
        };
        into_out(out_result, retargeted);
        Ok(())
    })
}

/// # Safety
/// `result` is NULL or live.
unsafe fn result_ref<'a>(result: *const MocapResult) -> Result<&'a MocapResult, Failure> {
    // SAFETY: forwarded.
    unsafe { handle(result, "result") }
}

/// Number of joints (0 if `result` is NULL).
///
/// # Safety
/// `result` is NULL or a live result.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn mocap_result_joint_count(result: *const MocapResult) -> usize {
    // SAFETY: the caller's contract.
    value(0, || Ok(unsafe { result_ref(result) }?.skeleton.len()))
}

/// The name of joint `index`, or NULL on a NULL result or an index out of range. Owned by
/// the result: valid until `mocap_result_free`.
///
/// # Safety
/// `result` is NULL or a live result.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn mocap_result_joint_name(result: *const MocapResult, index: usize) -> *const c_char {
    value(ptr::null(), || {
        // SAFETY: the caller's contract.
        let r = unsafe { result_ref(result) }?;
        index_check(index, r.joint_names.len(), "joint")?;
        Ok(r.joint_names[index].as_ptr())
    })
}

/// The parent of joint `index`: its index (always smaller than `index`), -1 for the root,
/// -2 on a NULL result or an index out of range.
///
/// # Safety
/// `result` is NULL or a live result.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn mocap_result_joint_parent(result: *const MocapResult, index: usize) -> i32 {
    value(-2, || {
        // SAFETY: the caller's contract.
        let r = unsafe { result_ref(result) }?;
        index_check(index, r.skeleton.len(), "joint")?;
        Ok(r.skeleton.joints[index].parent.map_or(-1, |p| p as i32))
    })
}

/// Number of frames (0 if `result` is NULL): the take's, for a solve.
///
/// # Safety
/// `result` is NULL or a live result.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn mocap_result_frame_count(result: *const MocapResult) -> usize {
    // SAFETY: the caller's contract.
    value(0, || Ok(unsafe { result_ref(result) }?.motion.frame_count()))
}

/// Frames per second (0 if `result` is NULL): the take's, for a solve.
///
/// # Safety
/// `result` is NULL or a live result.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn mocap_result_frame_rate(result: *const MocapResult) -> f64 {
    // SAFETY: the caller's contract.
    value(0.0, || Ok(unsafe { result_ref(result) }?.motion.frame_rate))
}

/// Number of clean markers (0 if `result` is NULL): for a solve, the take's markers the
/// suit solved, in the take's order (points it does not know are left out).
///
/// # Safety
/// `result` is NULL or a live result.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn mocap_result_marker_count(result: *const MocapResult) -> usize {
    // SAFETY: the caller's contract.
    value(0, || Ok(unsafe { result_ref(result) }?.clean_markers.labels.len()))
}

/// The label of clean marker `index` (the take's label), or NULL on a NULL result or an
/// index out of range. Owned by the result: valid until `mocap_result_free`.
///
/// # Safety
/// `result` is NULL or a live result.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn mocap_result_marker_label(result: *const MocapResult, index: usize) -> *const c_char {
    value(ptr::null(), || {
        // SAFETY: the caller's contract.
        let r = unsafe { result_ref(result) }?;
        index_check(index, r.marker_labels.len(), "marker")?;
        Ok(r.marker_labels[index].as_ptr())
    })
}

/// The suit the take was solved as (`cmu41`, `plug-in-gait`...) when `summary` is 0, else
/// one sentence on it (chosen or given, markers matched, model inputs filled); NULL for a
/// NULL result or one loaded from a file. Owned by the result: valid until
/// `mocap_result_free`.
///
/// # Safety
/// `result` is NULL or a live result.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn mocap_result_suit(result: *const MocapResult, summary: i32) -> *const c_char {
    value(ptr::null(), || {
        // SAFETY: the caller's contract.
        let r = unsafe { result_ref(result) }?;
        Ok(r.suit.get(usize::from(summary != 0)).map_or(ptr::null(), |s| s.as_ptr()))
    })
}

/// Number of warnings the solve or load produced (markers the take lacks, points the model
/// ignored; 0 if `result` is NULL).
///
/// # Safety
/// `result` is NULL or a live result.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn mocap_result_warning_count(result: *const MocapResult) -> usize {
    // SAFETY: the caller's contract.
    value(0, || Ok(unsafe { result_ref(result) }?.warnings.len()))
}

/// Warning `index` as text, or NULL on a NULL result or an index out of range. Owned by the
/// result: valid until `mocap_result_free`.
///
/// # Safety
/// `result` is NULL or a live result.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn mocap_result_warning(result: *const MocapResult, index: usize) -> *const c_char {
    value(ptr::null(), || {
        // SAFETY: the caller's contract.
        let r = unsafe { result_ref(result) }?;
        index_check(index, r.warnings.len(), "warning")?;
        Ok(r.warnings[index].as_ptr())
    })
}

/// Fills `out` (`joints * 3` floats) with the rest-pose world position of every joint.
///
/// # Safety
/// `result` is NULL or live; `out` is NULL or holds `joints * 3` floats.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn mocap_result_rest_positions(result: *const MocapResult, out: *mut f32) -> MocapStatus {
    status(|| {
        // SAFETY: the caller's contract.
        let r = unsafe { result_ref(result) }?;
        let rest = r.skeleton.rest_positions();
        // SAFETY: the caller's contract.
        let out = unsafe { out_floats(out, rest.len() * 3, "out") }?;
        for (o, p) in out.chunks_exact_mut(3).zip(&rest) {
            o.copy_from_slice(&p.to_array());
        }
        Ok(())
    })
}

/// Fills `out` (`frames` floats) with each frame's mean residual: the distance of the
/// solved markers from the captured ones, metres (NaN where the take had none of them, and
/// for a result loaded from a file). What says where a solve failed.
///
/// # Safety
/// `result` is NULL or live; `out` is NULL or holds `frames` floats.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn mocap_result_frame_residuals(result: *const MocapResult, out: *mut f32) -> MocapStatus {
    status(|| {
        // SAFETY: the caller's contract.
        let r = unsafe { result_ref(result) }?;
        // SAFETY: the caller's contract.
        let out = unsafe { out_floats(out, r.frame_residuals.len(), "out") }?;
        out.copy_from_slice(&r.frame_residuals);
        Ok(())
    })
}

/// Number of runs of frames whose mean residual is over 30 mm (the frames the solve did not
/// explain; 0 if `result` is NULL).
///
/// # Safety
/// `result` is NULL or a live result.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn mocap_result_flagged_count(result: *const MocapResult) -> usize {
    // SAFETY: the caller's contract.
    value(0, || Ok(unsafe { result_ref(result) }?.flagged.len()))
}

/// Run `index` of frames over 30 mm: its first and last frame (from 0, inclusive).
///
/// # Safety
/// `result` is NULL or live; `out_first` and `out_last` are NULL or writable.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn mocap_result_flagged(
    result: *const MocapResult,
    index: usize,
    out_first: *mut usize,
    out_last: *mut usize,
) -> MocapStatus {
    status(|| {
        // SAFETY: the caller's contract.
        let r = unsafe { result_ref(result) }?;
        index_check(index, r.flagged.len(), "index")?;
        if out_first.is_null() || out_last.is_null() {
            return Err(null(if out_first.is_null() { "out_first" } else { "out_last" }));
        }
        let (first, last) = r.flagged[index];
        // SAFETY: non-NULL and writable (the caller's contract).
        unsafe {
            *out_first = first;
            *out_last = last;
        }
        Ok(())
    })
}

/// Fills `out` (`frames * joints * 3` floats) with every joint's world position in every
/// frame (forward kinematics of the local transforms).
///
/// # Safety
/// `result` is NULL or live; `out` is NULL or holds `frames * joints * 3` floats.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn mocap_result_world_positions(result: *const MocapResult, out: *mut f32) -> MocapStatus {
    status(|| {
        // SAFETY: the caller's contract.
        let r = unsafe { result_ref(result) }?;
        let (frames, joints) = (r.motion.frame_count(), r.skeleton.len());
        // SAFETY: the caller's contract.
        let out = unsafe { out_floats(out, frames * joints * 3, "out") }?;
        for f in 0..frames {
            let world = r.motion.world_positions(&r.skeleton, f);
            for (o, p) in out[f * joints * 3..(f + 1) * joints * 3].chunks_exact_mut(3).zip(&world) {
                o.copy_from_slice(&p.to_array());
            }
        }
        Ok(())
    })
}

/// Fills `out` (`frames * joints * 4` floats) with every joint's rotation relative to its
/// parent (the root's: in the world), as unit quaternions `x y z w`.
///
/// # Safety
/// `result` is NULL or live; `out` is NULL or holds `frames * joints * 4` floats.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn mocap_result_local_rotations(result: *const MocapResult, out: *mut f32) -> MocapStatus {
    status(|| {
        // SAFETY: the caller's contract.
        let r = unsafe { result_ref(result) }?;
        // SAFETY: the caller's contract.
        let out = unsafe { out_floats(out, r.motion.rotations.len() * 4, "out") }?;
        for (o, q) in out.chunks_exact_mut(4).zip(&r.motion.rotations) {
            o.copy_from_slice(&q.to_array());
        }
        Ok(())
    })
}

/// Fills `out` (`frames * joints * 3` floats) with every joint's translation relative to
/// its parent (the root's: its world position; the others': usually their constant bone
/// offsets).
///
/// # Safety
/// `result` is NULL or live; `out` is NULL or holds `frames * joints * 3` floats.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn mocap_result_local_translations(result: *const MocapResult, out: *mut f32) -> MocapStatus {
    status(|| {
        // SAFETY: the caller's contract.
        let r = unsafe { result_ref(result) }?;
        // SAFETY: the caller's contract.
        let out = unsafe { out_floats(out, r.motion.translations.len() * 3, "out") }?;
        for (o, t) in out.chunks_exact_mut(3).zip(&r.motion.translations) {
            o.copy_from_slice(&t.to_array());
        }
        Ok(())
    })
}

/// Fills `out` (`frames * 3` floats) with the root joint's world position in every frame.
///
/// # Safety
/// `result` is NULL or live; `out` is NULL or holds `frames * 3` floats.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn mocap_result_root_translations(result: *const MocapResult, out: *mut f32) -> MocapStatus {
    status(|| {
        // SAFETY: the caller's contract.
        let r = unsafe { result_ref(result) }?;
        let frames = r.motion.frame_count();
        // SAFETY: the caller's contract.
        let out = unsafe { out_floats(out, frames * 3, "out") }?;
        for (f, o) in out.chunks_exact_mut(3).enumerate() {
            o.copy_from_slice(&r.motion.root_translation(f).to_array());
        }
        Ok(())
    })
}

/// Fills `out` (`frames * markers * 3` floats, the take's marker order) with the clean
/// markers: the model's markers placed on the solved skeleton (gaps filled), points the
/// model does not know passed through as captured (NaN where they were not measured).
///
/// # Safety
/// `result` is NULL or live; `out` is NULL or holds `frames * markers * 3` floats.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn mocap_result_clean_markers(result: *const MocapResult, out: *mut f32) -> MocapStatus {
    status(|| {
        // SAFETY: the caller's contract.
        let m = &unsafe { result_ref(result) }?.clean_markers;
        // SAFETY: the caller's contract.
        let out = unsafe { out_floats(out, m.positions.len() * 3, "out") }?;
        for (i, o) in out.chunks_exact_mut(3).enumerate() {
            o.copy_from_slice(&if m.valid[i] { m.positions[i].to_array() } else { [f32::NAN; 3] });
        }
        Ok(())
    })
}

/// Saves the result, the format chosen by the extension as `mocap solve` does: `.bvh`,
/// `.fbx`, `.glb`, `.gltf` write the animated skeleton (FBX and glTF also carry the solved
/// take's markers); `.c3d` and `.trc` write the clean markers.
///
/// # Safety
/// `result` is NULL or live; `path` is NULL or a NUL-terminated UTF-8 string.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn mocap_result_save(result: *const MocapResult, path: *const c_char) -> MocapStatus {
    status(|| {
        // SAFETY: the caller's contract.
        let r = unsafe { result_ref(result) }?;
        // SAFETY: the caller's contract.
        let path = unsafe { path_arg(path, "path") }?;
        if !Format::from_path(&path).is_some_and(|f| f.is_animation_format() || f.is_marker_format()) {
            return Err(Failure::new(
                MocapStatus::InvalidArgument,
                format!(
                    "{}: save as .bvh, .fbx, .glb, .gltf (animation) or .c3d, .trc (clean markers)",
                    path.display()
                ),
            ));
        }
        let written = mocap_formats::write_solve(
            &r.skeleton,
            &r.motion,
            r.input.as_deref(),
            &r.clean_markers,
            &path,
            &WriteOptions::default(),
        );
        written.map_err(|e| format_failure(&path, e))
    })
}

/// Frees a result (NULL is ignored); the strings it returned become invalid.
///
/// # Safety
/// `result` is NULL or a live result not used afterwards.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn mocap_result_free(result: *mut MocapResult) {
    if !result.is_null() {
        // SAFETY: made by Box::into_raw in this crate; freed once (the caller's contract).
        let _ = catch_unwind(AssertUnwindSafe(|| drop(unsafe { Box::from_raw(result) })));
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn last_error() -> String {
        // SAFETY: never NULL, NUL-terminated.
        unsafe { CStr::from_ptr(mocap_last_error()) }.to_str().unwrap().to_string()
    }

    #[test]
    fn null_handles_are_errors_with_messages() {
        unsafe {
            assert_eq!(mocap_take_load(ptr::null(), &mut ptr::null_mut()), MocapStatus::NullPointer);
            assert!(last_error().contains("path"), "{}", last_error());
            assert_eq!(mocap_take_load(c"x.c3d".as_ptr(), ptr::null_mut()), MocapStatus::NullPointer);
            assert!(last_error().contains("out_take"));
            assert_eq!(mocap_take_frame_count(ptr::null()), 0);
            assert_eq!(mocap_result_joint_parent(ptr::null(), 0), -2);
            assert!(mocap_result_joint_name(ptr::null(), 0).is_null());
            let mut result = ptr::dangling_mut();
            assert_eq!(mocap_solve(ptr::null(), ptr::null(), &mut result), MocapStatus::NullPointer);
            assert!(result.is_null(), "out-pointers are cleared on failure");
            assert_eq!(mocap_result_world_positions(ptr::null(), ptr::null_mut()), MocapStatus::NullPointer);
            mocap_take_free(ptr::null_mut());
            mocap_result_free(ptr::null_mut());
            mocap_solver_free(ptr::null_mut());
        }
    }

    #[test]
    fn errors_are_per_thread() {
        unsafe { mocap_take_load(ptr::null(), &mut ptr::null_mut()) };
        let here = last_error();
        let there = std::thread::spawn(last_error).join().unwrap();
        assert!(!here.is_empty());
        assert_eq!(there, "");
    }

    #[test]
    fn take_from_arrays_round_trips_and_checks_its_arguments() {
        let labels = [c"A".as_ptr(), c"B".as_ptr()];
        let xyz = [0.0f32, 1.0, 2.0, f32::NAN, 0.0, 0.0, 3.0, 4.0, 5.0, 6.0, 7.0, 8.0];
        let mut take = ptr::null_mut();
        unsafe {
            assert_eq!(
                mocap_take_from_arrays(2, 2, xyz.as_ptr(), ptr::null(), labels.as_ptr(), 60.0, &mut take),
                MocapStatus::Ok
            );
            assert_eq!((mocap_take_frame_count(take), mocap_take_marker_count(take)), (2, 2));
            assert_eq!(CStr::from_ptr(mocap_take_marker_label(take, 1)).to_str(), Ok("B"));
            assert!(mocap_take_marker_label(take, 2).is_null());
            assert!(last_error().contains("out of range"));
            let (mut back, mut valid) = ([0.0f32; 12], [9u8; 4]);
            assert_eq!(mocap_take_positions(take, back.as_mut_ptr(), valid.as_mut_ptr()), MocapStatus::Ok);
            assert_eq!(valid, [1, 0, 1, 1]);
            assert!(back[3].is_nan() && back[4].is_nan());
            assert_eq!(back[6..], xyz[6..]);
            mocap_take_free(take);

            let valid = [1u8, 1, 1, 1];
            let status = mocap_take_from_arrays(2, 2, xyz.as_ptr(), valid.as_ptr(), labels.as_ptr(), 60.0, &mut take);
            assert_eq!(status, MocapStatus::InvalidArgument);
            assert!(last_error().contains("frame 0 marker 1"), "{}", last_error());
            let status = mocap_take_from_arrays(2, 2, xyz.as_ptr(), ptr::null(), labels.as_ptr(), 0.0, &mut take);
            assert_eq!(status, MocapStatus::InvalidArgument);
            let status =
                mocap_take_from_arrays(usize::MAX, 2, xyz.as_ptr(), ptr::null(), labels.as_ptr(), 60.0, &mut take);
            assert_eq!(status, MocapStatus::InvalidArgument);
            let bad = [c"A".as_ptr(), ptr::null()];
            let status = mocap_take_from_arrays(2, 2, xyz.as_ptr(), ptr::null(), bad.as_ptr(), 60.0, &mut take);
            assert_eq!(status, MocapStatus::NullPointer);
            assert!(last_error().contains("labels[1]"));
            assert!(take.is_null());
        }
    }
}
