//! The training windows: both passes over a take cut into windows, outliers handled once,
//! registered with F_MR, and turned into the networks' inputs and targets.

use super::card::Shape;
use crate::data::{TakeSet, global_joints};
use crate::inference::ModelError;
use crate::kinematics::SkinLayout;
use crate::normalise::{
    CleanedSpan, Normalisation, RegistrationInputs, WindowSpan, clean_windows, register_take, window_spans,
};
use crate::outliers::CleanedWindow;
use crate::registration::RigidTransform;
use mocap_core::{Quat, Vec3};
use mocap_synth::shard::{NO_JOINT, TakeRecord};

/// Training windows, row-major per window.
#[derive(Clone, Debug, Default)]
pub struct Windows {
    /// Solver inputs: `window * M * 4` (registered markers, then validity, per frame and
    /// marker).
    pub inputs: Vec<f32>,
    /// Motion: `window * (4 J + 3)`, time-major.
    pub motion: Vec<f32>,
    /// Skeleton offsets: `3 J`.
    pub skeleton: Vec<f32>,
    /// Configuration: `3 M slots`.
    pub config: Vec<f32>,
    /// Clean markers in the window frame: `window * M * 3`.
    pub clean: Vec<f32>,
    /// Joint positions in the window frame: `window * J * 3`.
    pub joints: Vec<f32>,
    /// Number of windows.
    pub count: usize,
}

impl Windows {
    pub(crate) fn append(&mut self, other: Windows) {
        self.inputs.extend(other.inputs);
        self.motion.extend(other.motion);
        self.skeleton.extend(other.skeleton);
        self.config.extend(other.config);
        self.clean.extend(other.clean);
        self.joints.extend(other.joints);
        self.count += other.count;
    }
}

/// The skinning layout of a take's marker set (joints and weights are the set's, the same
/// for every suit).
pub fn skin_layout(take: &TakeRecord) -> SkinLayout {
    let slots =
        take.marker_joints.iter().map(|j| j.iter().filter(|&&x| x != NO_JOINT).count()).max().unwrap_or(1).max(1);
    let (mut joints, mut weights) = (Vec::new(), Vec::new());
    for (j, w) in take.marker_joints.iter().zip(&take.marker_weights) {
        for k in 0..slots {
            let used = j[k] != NO_JOINT;
            joints.push(if used { j[k] as usize } else { 0 });
            weights.push(if used { w[k] } else { 0.0 });
        }
    }
    SkinLayout { slots, joints, weights }
}

/// A quaternion made sign-continuous with `previous` (or with w >= 0 when there is none).
pub(crate) fn continuous(q: Quat, previous: Option<Quat>) -> Quat {
    let flip = match previous {
        Some(p) => p.dot(q) < 0.0,
        None => q.w < 0.0,
    };
    if flip { -q } else { q }
}

/// The windows of one take, both passes, from its cleaned passes.
pub(crate) fn take_windows(
    set: &TakeSet,
    take: &TakeRecord,
    cleaned: Vec<(usize, Vec<CleanedSpan>)>,
    shape: &Shape,
    normalisation: &Normalisation,
    inputs: RegistrationInputs,
) -> Result<Windows, ModelError> {
    let (m, j, t) = (shape.markers, shape.joints, shape.window);
    let layout = skin_layout(take);
    let mut out = Windows::default();
    for (start, spans) in register_passes(cleaned, m, normalisation, inputs)? {
        for (frames, transform, local, valid) in spans {
            out.inputs.extend(window_input(&local, &valid));
            let mut previous_root = None;
            for f in frames.clone() {
                let f = start + f;
                let rotations = &take.rotations[f * j..(f + 1) * j];
                let root = continuous(transform.apply_rotation(rotations[0]), previous_root);
                previous_root = Some(root);
                out.motion.extend(root.to_array());
                out.motion.extend(transform.apply(take.root_translation[f]).to_array());
                for q in &rotations[1..] {
                    out.motion.extend(continuous(*q, None).to_array());
                }
                for c in &take.clean[f * m..(f + 1) * m] {
                    out.clean.extend(transform.apply(*c).to_array());
                }
                for (_, p) in global_joints(&set.meta, take, f) {
                    out.joints.extend(transform.apply(p).to_array());
                }
            }
            out.skeleton.extend(take.skeleton_offsets.iter().flat_map(|o| o.to_array()));
            for (marker, offsets) in take.marker_offsets.iter().enumerate() {
                for (k, o) in offsets.iter().enumerate().take(layout.slots) {
                    let used = take.marker_joints[marker][k] != NO_JOINT;
                    out.config.extend(if used { o.to_array() } else { [0.0; 3] });
                }
            }
            out.count += 1;
            debug_assert_eq!(frames.len(), t);
        }
    }
    Ok(out)
}

/// One registered window: its frames (relative to the pass start), the registration, the
/// local markers and their validity.
pub(crate) type RegisteredWindow = (std::ops::Range<usize>, RigidTransform, Vec<Vec3>, Vec<bool>);

/// The windows of both passes over a take of `frames` frames (see the module
/// documentation): `(first frame of the pass, its windows relative to it)`.
pub(crate) fn pass_spans(frames: usize, window: usize) -> Vec<(usize, Vec<WindowSpan>)> {
    let start = window / 2;
    let mut passes = vec![(0, window_spans(frames, window))];
    if frames > window && frames - start >= window {
        passes.push((start, window_spans(frames - start, window)));
    }
    passes
}

/// The take with its outliers handled once, in the first pass's windows, each window's
/// result kept for the frames it owns; both passes cut their windows from it. Handling
/// them once per pass instead cost twice as much (O2 was two thirds of a whole solve) for
/// network inputs that differ only in which half-window's statistics judged a cell.
/// Windows are cleaned a chunk at a time, in parallel, so only a chunk's copies exist.
/// Which cells were outliers and which were filled is kept only `for_training`.
pub(crate) fn clean_whole_take(
    markers: &[Vec3],
    valid: &[bool],
    m: usize,
    normalisation: &Normalisation,
    for_training: bool,
) -> CleanedTake {
    let cells = markers.len();
    let flags = if for_training { cells } else { 0 };
    let mut whole = CleanedTake {
        changed: Vec::new(),
        valid: vec![false; cells],
        outliers: vec![false; flags],
        filled: vec![false; flags],
    };
    let config = normalisation.outlier_config();
    for chunk in window_spans(cells / m, normalisation.window).chunks(CHUNK_WINDOWS) {
        for (span, c) in chunk.iter().zip(clean_windows(chunk, markers, valid, m, &config)) {
            let offset = (span.owned.start - span.frames.start) * m;
            let to = span.owned.start * m..span.owned.end * m;
            whole.changed.extend(
                to.clone()
                    .zip(&c.markers[offset..])
                    .filter(|&(cell, p)| *p != markers[cell])
                    .map(|(cell, p)| (cell, *p)),
            );
            whole.valid[to.clone()].copy_from_slice(&c.valid[offset..]);
            if for_training {
                whole.outliers[to.clone()].copy_from_slice(&c.outliers[offset..]);
                whole.filled[to].copy_from_slice(&c.filled[offset..]);
            }
        }
    }
    whole
}

/// A take with its outliers handled ([`clean_whole_take`]): the positions it changed (filled
/// gaps, replaced outliers; a few cells in ten) rather than a second copy of every
/// position, which for an hour-long take is a hundred megabytes.
pub(crate) struct CleanedTake {
    /// (cell, new position) of every cell whose position changed, in cell order.
    pub(crate) changed: Vec<(usize, Vec3)>,
    /// Per cell, as [`CleanedWindow`]'s fields (the last two empty but in training).
    pub(crate) valid: Vec<bool>,
    pub(crate) outliers: Vec<bool>,
    pub(crate) filled: Vec<bool>,
}

impl CleanedTake {
    /// The cleaned positions of `cells`, the take's `markers` there with the changes applied.
    pub(crate) fn markers(&self, markers: &[Vec3], cells: std::ops::Range<usize>) -> Vec<Vec3> {
        let mut out = markers[cells.clone()].to_vec();
        let first = self.changed.partition_point(|&(cell, _)| cell < cells.start);
        for &(cell, p) in self.changed[first..].iter().take_while(|&&(cell, _)| cell < cells.end) {
            out[cell - cells.start] = p;
        }
        out
    }
}

/// Outlier handling of both passes over a take, as training needs it: `(first frame,
/// windows)`, every window cut from [`clean_whole_take`].
pub(crate) fn clean_passes(
    markers: &[Vec3],
    valid: &[bool],
    m: usize,
    normalisation: &Normalisation,
) -> Vec<(usize, Vec<CleanedSpan>)> {
    let whole = clean_whole_take(markers, valid, m, normalisation, true);
    pass_spans(markers.len() / m, normalisation.window)
        .into_iter()
        .map(|(start, spans)| {
            let windows = spans
                .into_iter()
                .map(|span| {
                    let cells = (start + span.frames.start) * m..(start + span.frames.end) * m;
                    let cleaned = CleanedWindow {
                        markers: whole.markers(markers, cells.clone()),
                        valid: whole.valid[cells.clone()].to_vec(),
                        outliers: whole.outliers[cells.clone()].to_vec(),
                        filled: whole.filled[cells].to_vec(),
                        reference_frame: None,
                    };
                    CleanedSpan { span, cleaned }
                })
                .collect();
            (start, windows)
        })
        .collect()
}

/// Registration of cleaned passes.
pub(crate) fn register_passes(
    cleaned: Vec<(usize, Vec<CleanedSpan>)>,
    m: usize,
    normalisation: &Normalisation,
    inputs: RegistrationInputs,
) -> Result<Vec<(usize, Vec<RegisteredWindow>)>, ModelError> {
    cleaned
        .into_iter()
        .map(|(start, spans)| {
            let local = register_take(spans, m, normalisation.registration, inputs)
                .map_err(|e| ModelError::Incompatible(e.to_string()))?;
            Ok((
                start,
                local
                    .into_iter()
                    .map(|w| {
                        (w.cleaned.span.frames.clone(), w.local.transform, w.local.markers, w.cleaned.cleaned.valid)
                    })
                    .collect(),
            ))
        })
        .collect()
}

/// The solver's input of one window: per frame and marker the local position and the
/// validity flag.
pub(crate) fn window_input(local: &[Vec3], valid: &[bool]) -> Vec<f32> {
    local.iter().zip(valid).flat_map(|(p, &v)| [p.x, p.y, p.z, if v { 1.0 } else { 0.0 }]).collect()
}

/// Windows are registered and encoded this many at a time, so that an hour-long take holds
/// a few megabytes of network inputs at once, not gigabytes.
pub(crate) const CHUNK_WINDOWS: usize = 256;
