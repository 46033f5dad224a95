/*!
Rigid registration: the best rigid transform between two point sets, and the window
normalisation of the paper (section 3.4) that moves a window of raw markers into the
local frame of its reference markers' rest (T-pose) layout.

# The fit
[`fit_rigid`] is Horn's closed-form quaternion method (Horn 1987): the rotation is the
eigenvector of the largest eigenvalue of a 4x4 symmetric matrix built from the weighted
cross-covariance of the centred points; the moments and the rotation are
`mocap_core::rigid`'s (the one rigid fit of the workspace), in f64, and the result is always
a proper rotation (no reflection fix-up as with an SVD). Degenerate inputs (no points, coincident points, collinear points) get a defined
answer and a [`Degeneracy`] flag instead of an arbitrary rotation.

# Window normalisation
A [`Normaliser`] holds the reference markers (the paper and Holden use 8 markers around the
spine) with their rest layout and a [`Registration`] strategy, and turns each window into
local coordinates with one rigid transform fitted on one of its frames:

- **R0** ([`Registration::None`]): the identity.
- **R1** ([`Registration::FirstFrame`]): the window's first frame.
- **R2** ([`Registration::Reliable`]): the paper's method. A [`ReliabilityModel`] (the
  network F_MR, trained elsewhere) predicts the reliability of each reference marker in
  each frame; frames whose reference markers all exceed the threshold (0.8) are reliable;
  of those the frame whose transform has the smallest rotation wins; with none, the
  previous window's transform is reused.

A frame is only usable when its fit is well posed (at least three valid reference markers,
not collinear); R1 takes the first usable frame. When nothing in the window is usable the
previous window's transform is reused, and the identity stands in before any window had
one. [`NormalisedWindow`] carries the transform and maps outputs (points, rotations) back.

The released MoCap-Solver code fits this transform on the *clean* markers of each window
(`generate_test_windows_data.py` passes `M`, not the raw `M1`, to `get_transfer_matrix`) and
picks the frame of smallest rotation over the whole window with no reliability network, so
its numbers come with oracle registration. Here the transform only ever sees raw markers.
*/

use mocap_core::rigid::{Centring, PairMoments, symmetric_eigen, symmetric_eigenvalues3, weighted_moments};
use mocap_core::{Quat, Vec3};

/// A rigid transform (rotation then translation, no scale): `p ↦ rotation * p + translation`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct RigidTransform {
    /// The rotation (a unit quaternion).
    pub rotation: Quat,
    /// The translation, in metres, applied after the rotation.
    pub translation: Vec3,
}

impl Default for RigidTransform {
    fn default() -> Self {
        Self::IDENTITY
    }
}

impl RigidTransform {
    /// The transform that changes nothing.
    pub const IDENTITY: RigidTransform = RigidTransform { rotation: Quat::IDENTITY, translation: Vec3::ZERO };

    /// Transforms a point.
    pub fn apply(&self, point: Vec3) -> Vec3 {
        self.rotation * point + self.translation
    }

    /// Transforms an orientation (a global joint rotation): `rotation * orientation`.
    pub fn apply_rotation(&self, orientation: Quat) -> Quat {
        self.rotation * orientation
    }

    /// The transform that undoes this one.
    pub fn inverse(&self) -> RigidTransform {
        let rotation = self.rotation.inverse();
        RigidTransform { rotation, translation: -(rotation * self.translation) }
    }

    /// The angle of the rotation in radians, in [0, π].
    pub fn angle(&self) -> f32 {
        let q = self.rotation.normalize();
        2.0 * q.xyz().length().atan2(q.w.abs())
    }
}

/// Why a rigid fit is not fully determined by its points.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Degeneracy {
    /// Three or more non-collinear points: the fit is unique.
    None,
    /// The points lie on a line: the rotation about it is undetermined, and the fit returns
    /// the smallest rotation that aligns the lines.
    Collinear,
    /// The points (of either set) are all at one place: only the translation is
    /// determined, and the rotation is the identity.
    Coincident,
    /// No point has a positive weight: the fit is the identity.
    Empty,
}

/// The result of [`fit_rigid`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct RigidFit {
    /// The transform mapping the source points onto the target points.
    pub transform: RigidTransform,
    /// Weighted root-mean-square distance between transformed source and target points, in
    /// metres.
    pub rms: f32,
    /// Whether the points determined the transform.
    pub degeneracy: Degeneracy,
}

/// A point spread below this (metres, rms about the centroid) counts as coincident: a
/// micrometre is far below marker noise.
const COINCIDENT_SPREAD: f64 = 1e-6;
/// A point set whose rms distance from its principal line is below this fraction of its rms
/// extent along it counts as collinear (1 mm over 1 m): a rotation about the line would
/// then be decided by noise.
const COLLINEAR_RATIO: f64 = 1e-3;

/// The rigid transform that best maps `source` onto `target` in the weighted least-squares
/// sense: it minimises `Σ w_i |R s_i + t - d_i|²` over rotations `R` and translations `t`.
///
/// Points with a weight of zero (or a non-finite weight or position) are ignored, so a
/// validity mask is passed as weights of 1 and 0. Degenerate configurations return a
/// defined transform, flagged in [`RigidFit::degeneracy`].
///
/// # Shapes
/// `source`, `target` and `weights` have one entry per point, in the same order.
///
/// # Panics
/// If the three slices differ in length.
///
/// # Example
/// ```
/// use mocap_core::{Quat, Vec3};
/// use mocap_solver::registration::{Degeneracy, fit_rigid};
///
/// let source = [Vec3::ZERO, Vec3::X, Vec3::Y, Vec3::Z];
/// let rotation = Quat::from_rotation_z(0.5);
/// let target: Vec<Vec3> = source.iter().map(|&p| rotation * p + Vec3::new(1.0, 2.0, 3.0)).collect();
/// let fit = fit_rigid(&source, &target, &[1.0; 4]);
/// assert_eq!(fit.degeneracy, Degeneracy::None);
/// assert!((fit.transform.rotation * Vec3::X - rotation * Vec3::X).length() < 1e-5);
/// assert!((fit.transform.translation - Vec3::new(1.0, 2.0, 3.0)).length() < 1e-5);
/// ```
pub fn fit_rigid(source: &[Vec3], target: &[Vec3], weights: &[f32]) -> RigidFit {
    assert_eq!(source.len(), target.len(), "source and target differ in length");
    assert_eq!(source.len(), weights.len(), "weights and points differ in length");
    let used = |i: usize| weights[i] > 0.0 && weights[i].is_finite() && source[i].is_finite() && target[i].is_finite();

    // One pass of weighted moments about the first point used (a shift that keeps the
    // centring from cancelling digits), then centred algebraically.
    let pairs = (0..source.len())
        .filter(|&i| used(i))
        .map(|i| (source[i].as_dvec3(), target[i].as_dvec3(), f64::from(weights[i])));
    let Some(moments) = weighted_moments(pairs, Centring::FirstPair) else {
        return RigidFit { transform: RigidTransform::IDENTITY, rms: 0.0, degeneracy: Degeneracy::Empty };
    };
    let PairMoments { total, source_centre, target_centre, source_covariance: cov_s, target_covariance: cov_t, cross } =
        moments;
    let (sc, tc) = (source_centre.to_array(), target_centre.to_array());
    let (shape_s, shape_t) = (shape(cov_s, total), shape(cov_t, total));
    let degeneracy = match (shape_s, shape_t) {
        (Degeneracy::Coincident, _) | (_, Degeneracy::Coincident) => Degeneracy::Coincident,
        (Degeneracy::Collinear, _) | (_, Degeneracy::Collinear) => Degeneracy::Collinear,
        _ => Degeneracy::None,
    };

    let rotation = match degeneracy {
        Degeneracy::Coincident => Quat::IDENTITY,
        Degeneracy::Collinear => {
            // The smallest rotation taking the source line onto the target line, with the
            // line directions paired the way the points are.
            let (axis_s, mut v) = (principal_axis(cov_s), principal_axis(cov_t));
            let along: f64 = (0..3).map(|r| (0..3).map(|c| axis_s[r] * cross[r][c] * v[c]).sum::<f64>()).sum();
            if along < 0.0 {
                v = v.map(|x| -x);
            }
            Quat::from_rotation_arc(to_vec3(axis_s), to_vec3(v))
        }
        _ => moments.rotation().as_quat().normalize(),
    };
    let translation = to_vec3(tc) - rotation * to_vec3(sc);
    let transform = RigidTransform { rotation, translation };

    let mut sq = 0.0f64;
    for i in (0..source.len()).filter(|&i| used(i)) {
        sq += f64::from(weights[i]) * f64::from((transform.apply(source[i]) - target[i]).length_squared());
    }
    RigidFit { transform, rms: (sq / total).sqrt() as f32, degeneracy }
}

fn to_vec3(v: [f64; 3]) -> Vec3 {
    Vec3::new(v[0] as f32, v[1] as f32, v[2] as f32)
}

/// The shape of a point set from its weighted covariance (`total` the weight sum), with
/// `None` standing for "spans a plane or more".
fn shape(cov: [[f64; 3]; 3], total: f64) -> Degeneracy {
    // Most point sets are plainly spread, which two invariants show without the eigenvalues
    // (a trigonometric solve, a tenth of the outlier replacement's rigid fits): with
    // eigenvalues λ1 ≥ λ2 ≥ λ3 ≥ 0, the trace is at most 3 λ1 and the sum of the principal 2x2
    // minors at most 3 λ1 λ2, so λ1 ≥ trace / 3 and λ2 / λ1 ≥ minors / (3 trace²). Both
    // tests keep a factor of 4 to spare, so rounding cannot make them disagree with the
    // eigenvalues.
    let trace = cov[0][0] + cov[1][1] + cov[2][2];
    let minors = cov[0][0] * cov[1][1] - cov[0][1] * cov[1][0] + cov[0][0] * cov[2][2] - cov[0][2] * cov[2][0]
        + cov[1][1] * cov[2][2]
        - cov[1][2] * cov[2][1];
    if trace / (3.0 * total) > 4.0 * COINCIDENT_SPREAD * COINCIDENT_SPREAD
        && minors > 4.0 * 3.0 * COLLINEAR_RATIO * COLLINEAR_RATIO * trace * trace
    {
        return Degeneracy::None;
    }
    let [largest, middle, _] = symmetric_eigenvalues3(cov);
    let extent = (largest.max(0.0) / total).sqrt();
    let lateral = (middle.max(0.0) / total).sqrt();
    if extent < COINCIDENT_SPREAD {
        Degeneracy::Coincident
    } else if lateral < COLLINEAR_RATIO * extent {
        Degeneracy::Collinear
    } else {
        Degeneracy::None
    }
}

/// The principal axis of a point set from its covariance: the eigenvector of the largest
/// eigenvalue (needed only for collinear sets, so the full decomposition is rare).
fn principal_axis(cov: [[f64; 3]; 3]) -> [f64; 3] {
    let (values, vectors) = symmetric_eigen(cov);
    let best = (0..3).max_by(|&a, &b| values[a].total_cmp(&values[b])).unwrap_or(0);
    std::array::from_fn(|r| vectors[r][best])
}

/// The reliability of a raw marker from its distance `d` (metres) to the clean marker,
/// equation 3-5 of the paper: 1 up to 50 mm, falling linearly (`1.2 - 4 d`, d in metres) to 0
/// at 300 mm. These are the training targets of the reliability network F_MR.
pub fn marker_reliability(distance: f32) -> f32 {
    (1.2 - 4.0 * distance).clamp(0.0, 1.0)
}

/// The reliability threshold of R2: a frame is reliable when all its reference markers are
/// predicted above it (paper, section 3.4).
pub const RELIABLE_THRESHOLD: f32 = 0.8;

/// Predicts, for each frame of a window of markers, how reliable each reference marker is
/// (the paper's F_MR). Implemented by the trained network; R2 needs one. A whole window is
/// asked at once so a network runs one batch, not one call per frame.
pub trait ReliabilityModel: Sync {
    /// The reliability in [0, 1] of each reference marker, in the order of
    /// [`ReferenceLayout::markers`], for each frame of markers in global coordinates.
    ///
    /// # Shapes
    /// `markers` and `valid` are frame-major (`frames * marker_count` entries); the result
    /// is frame-major too: `frames * reference markers` values.
    fn reliabilities(&self, markers: &[Vec3], valid: &[bool], marker_count: usize) -> Vec<f32>;
}

/// The reference markers and where they sit in the rest (T-pose) layout that normalised
/// windows are expressed in.
#[derive(Clone, Debug, PartialEq)]
pub struct ReferenceLayout {
    /// Indices of the reference markers in the marker set.
    pub markers: Vec<usize>,
    /// Rest positions of the reference markers, in metres, in the order of `markers`.
    pub rest: Vec<Vec3>,
}

/// How a window is registered to the rest layout.
#[derive(Clone, Copy)]
pub enum Registration<'m> {
    /// R0: no registration (the identity).
    None,
    /// R1: fit on the first frame of the window (the first whose fit is well posed).
    FirstFrame,
    /// R2: fit on the reliable frame of smallest rotation, reliability predicted by `model`.
    Reliable {
        /// The reliability predictor (F_MR).
        model: &'m dyn ReliabilityModel,
        /// Reliability every reference marker of a frame must exceed for the frame to be
        /// reliable; the paper uses [`RELIABLE_THRESHOLD`].
        threshold: f32,
    },
}

/// Which transform a window was normalised with.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum FrameChoice {
    /// R0: the identity, by choice.
    Identity,
    /// The fit on this frame of the window.
    Frame(usize),
    /// The previous window's transform: no frame of this one qualified.
    Previous,
    /// The identity, because no frame qualified and there was no previous window.
    Unregistered,
}

/// A window of markers in local coordinates, with the transform that put it there.
#[derive(Clone, Debug, PartialEq)]
pub struct NormalisedWindow {
    /// Global to local coordinates.
    pub transform: RigidTransform,
    /// Where the transform came from.
    pub choice: FrameChoice,
    /// The markers in local coordinates, frame-major; invalid markers are at the local
    /// origin (Holden's zero fill, in the space the network sees).
    pub markers: Vec<Vec3>,
}

impl NormalisedWindow {
    /// Moves points predicted in local coordinates (markers, joint positions) back to
    /// global coordinates, in place.
    ///
    /// # Shapes
    /// Any number of points, in any order.
    pub fn points_to_global(&self, points: &mut [Vec3]) {
        let inverse = self.transform.inverse();
        points.iter_mut().for_each(|p| *p = inverse.apply(*p));
    }

    /// Moves global joint rotations predicted in local coordinates back to global
    /// coordinates, in place (local joint rotations need no change).
    ///
    /// # Shapes
    /// Any number of rotations, in any order.
    pub fn rotations_to_global(&self, rotations: &mut [Quat]) {
        let inverse = self.transform.inverse();
        rotations.iter_mut().for_each(|q| *q = inverse.apply_rotation(*q));
    }
}

/// Normalises consecutive windows of one take; it remembers the last window's transform for
/// the fallback, so windows must be given in order (call [`Normaliser::reset`] between takes).
pub struct Normaliser<'m> {
    layout: ReferenceLayout,
    registration: Registration<'m>,
    previous: Option<RigidTransform>,
}

/// A candidate frame of a window: its index and fit.
struct Candidate {
    frame: usize,
    transform: RigidTransform,
}

impl<'m> Normaliser<'m> {
    /// A normaliser for one reference layout and strategy.
    ///
    /// # Panics
    /// If the layout's `markers` and `rest` differ in length.
    pub fn new(layout: ReferenceLayout, registration: Registration<'m>) -> Self {
        assert_eq!(layout.markers.len(), layout.rest.len(), "reference markers and rest positions differ in length");
        Normaliser { layout, registration, previous: None }
    }

    /// Forgets the previous window (for the start of a new take).
    pub fn reset(&mut self) {
        self.previous = None;
    }

    /// Normalises one window of raw (or cleaned) markers.
    ///
    /// # Shapes
    /// `markers` and `valid` are frame-major: `frames * marker_count` entries, entry
    /// `frame * marker_count + marker`.
    ///
    /// # Panics
    /// If the shapes disagree, a reference marker index is out of range, or the reliability
    /// model returns the wrong number of values.
    pub fn normalise(&mut self, markers: &[Vec3], valid: &[bool], marker_count: usize) -> NormalisedWindow {
        assert_eq!(markers.len(), valid.len(), "markers and validity differ in length");
        assert!(marker_count > 0 && markers.len().is_multiple_of(marker_count), "not a whole number of frames");
        assert!(self.layout.markers.iter().all(|&m| m < marker_count), "reference marker out of range");
        let frames = markers.len() / marker_count;
        let frame = |f: usize| f * marker_count..(f + 1) * marker_count;

        let chosen = match self.registration {
            Registration::None => Some((RigidTransform::IDENTITY, FrameChoice::Identity)),
            Registration::FirstFrame => (0..frames)
                .find_map(|f| self.candidate(f, &markers[frame(f)], &valid[frame(f)]))
                .map(|c| (c.transform, FrameChoice::Frame(c.frame))),
            Registration::Reliable { model, threshold } => {
                let mut reliable: Option<Candidate> = None;
                // Before any window had a transform, the least unreliable frame stands in.
                let mut least_unreliable: Option<(f32, Candidate)> = None;
                let references = self.layout.markers.len();
                let all = model.reliabilities(markers, valid, marker_count);
                assert_eq!(all.len(), frames * references, "one reliability per frame and reference marker");
                for f in 0..frames {
                    let Some(c) = self.candidate(f, &markers[frame(f)], &valid[frame(f)]) else { continue };
                    let r = &all[f * references..(f + 1) * references];
                    let worst = r.iter().copied().fold(f32::INFINITY, f32::min);
                    if worst > threshold {
                        if reliable.as_ref().is_none_or(|b| c.transform.angle() < b.transform.angle()) {
                            reliable = Some(c);
                        }
                    } else if least_unreliable.as_ref().is_none_or(|(w, _)| worst > *w) {
                        least_unreliable = Some((worst, c));
                    }
                }
                match (reliable, self.previous) {
                    (Some(c), _) => Some((c.transform, FrameChoice::Frame(c.frame))),
                    (None, Some(_)) => None,
                    (None, None) => least_unreliable.map(|(_, c)| (c.transform, FrameChoice::Frame(c.frame))),
                }
            }
        };
        let (transform, choice) = chosen.unwrap_or(match self.previous {
            Some(t) => (t, FrameChoice::Previous),
            None => (RigidTransform::IDENTITY, FrameChoice::Unregistered),
        });
        if !matches!(choice, FrameChoice::Unregistered) {
            self.previous = Some(transform);
        }
        let markers =
            markers.iter().zip(valid).map(|(&p, &v)| if v { transform.apply(p) } else { Vec3::ZERO }).collect();
        NormalisedWindow { transform, choice, markers }
    }

    /// The fit of one frame's reference markers to the rest layout, if well posed.
    fn candidate(&self, frame: usize, markers: &[Vec3], valid: &[bool]) -> Option<Candidate> {
        let source: Vec<Vec3> = self.layout.markers.iter().map(|&m| markers[m]).collect();
        let weights: Vec<f32> = self.layout.markers.iter().map(|&m| if valid[m] { 1.0 } else { 0.0 }).collect();
        let fit = fit_rigid(&source, &self.layout.rest, &weights);
        (fit.degeneracy == Degeneracy::None).then_some(Candidate { frame, transform: fit.transform })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn reliability_follows_equation_3_5() {
        assert_eq!(marker_reliability(0.0), 1.0);
        assert_eq!(marker_reliability(0.05), 1.0);
        assert!((marker_reliability(0.1) - 0.8).abs() < 1e-6);
        assert!((marker_reliability(0.2) - 0.4).abs() < 1e-6);
        assert_eq!(marker_reliability(0.3), 0.0);
        assert_eq!(marker_reliability(1.0), 0.0);
    }

    #[test]
    fn inverse_undoes_and_angle_measures() {
        let t = RigidTransform { rotation: Quat::from_rotation_y(2.5), translation: Vec3::new(0.3, -1.0, 2.0) };
        let p = Vec3::new(0.1, 0.2, 0.3);
        assert!((t.inverse().apply(t.apply(p)) - p).length() < 1e-6);
        assert!((t.angle() - 2.5).abs() < 1e-5);
        assert!((RigidTransform { rotation: -t.rotation, ..t }.angle() - 2.5).abs() < 1e-5);
    }
}
