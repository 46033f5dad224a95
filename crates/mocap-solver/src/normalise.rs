/*!
The paper's robust normalisation (section 3.4) over a whole take: the take is cut into
windows, each window has its outliers handled ([`crate::outliers`]) and is then registered
to the rest layout of the reference markers ([`crate::registration`]).

Windows are `window` frames long and start every `window` frames; a take whose length is
not a multiple gets one last window ending at its last frame, which overlaps the one before
it and *owns* only the frames that one did not cover. A take shorter than a window is one
window. Every frame is owned by exactly one window, so a solver's output is one prediction
per frame.

The same [`Normalisation`] settings are used to cut training examples and to solve, so a
network sees at run time what it saw in training.
*/

use crate::outliers::{CleanedWindow, OutlierConfig, OutlierStrategy, clean_window};
use crate::registration::{
    NormalisedWindow, Normaliser, RELIABLE_THRESHOLD, ReferenceLayout, Registration, ReliabilityModel,
};
use mocap_core::Vec3;
use std::ops::Range;

/// The paper's window length, in frames.
pub const DEFAULT_WINDOW: usize = 64;

/// Which registration strategy (R0, R1, R2 of the paper's Table 4).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, serde::Serialize, serde::Deserialize)]
pub enum RegistrationStrategy {
    /// R0: none.
    None,
    /// R1: the first usable frame of each window.
    FirstFrame,
    /// R2: the reliable frame of smallest rotation, reliability predicted by F_MR.
    Reliable,
}

impl RegistrationStrategy {
    /// The paper's short name: `R0`, `R1`, `R2`.
    pub fn code(self) -> &'static str {
        match self {
            RegistrationStrategy::None => "R0",
            RegistrationStrategy::FirstFrame => "R1",
            RegistrationStrategy::Reliable => "R2",
        }
    }
}

/// The paper's short name of an outlier strategy: `O0`, `O1`, `O2`.
pub fn outlier_code(strategy: OutlierStrategy) -> &'static str {
    match strategy {
        OutlierStrategy::None => "O0",
        OutlierStrategy::MarkMissing => "O1",
        OutlierStrategy::Replace => "O2",
    }
}

/// How raw markers are normalised before a network sees them.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Normalisation {
    /// Frames per window.
    pub window: usize,
    /// Outlier strategy (O0, O1, O2).
    pub outliers: OutlierStrategy,
    /// Outlier threshold, metres.
    pub threshold: f32,
    /// Registration strategy (R0, R1, R2).
    pub registration: RegistrationStrategy,
}

impl Default for Normalisation {
    /// The paper's: 64-frame windows, O2 at 300 mm, R2.
    fn default() -> Self {
        Normalisation {
            window: DEFAULT_WINDOW,
            outliers: OutlierStrategy::Replace,
            threshold: crate::outliers::DEFAULT_THRESHOLD,
            registration: RegistrationStrategy::Reliable,
        }
    }
}

impl Normalisation {
    /// `O2R2`-style name.
    pub fn code(&self) -> String {
        format!("{}{}", outlier_code(self.outliers), self.registration.code())
    }

    /// The outlier settings of [`clean_window`].
    pub fn outlier_config(&self) -> OutlierConfig {
        OutlierConfig { strategy: self.outliers, threshold: self.threshold, ..OutlierConfig::default() }
    }
}

/// One window of a take.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct WindowSpan {
    /// The take's frames the window holds.
    pub frames: Range<usize>,
    /// The frames it owns (a suffix of `frames`).
    pub owned: Range<usize>,
}

/// The windows of a take of `frames` frames (see the module documentation).
pub fn window_spans(frames: usize, window: usize) -> Vec<WindowSpan> {
    let window = window.max(1);
    if frames <= window {
        return if frames == 0 { Vec::new() } else { vec![WindowSpan { frames: 0..frames, owned: 0..frames }] };
    }
    let mut spans: Vec<WindowSpan> = (0..frames / window)
        .map(|k| k * window..(k + 1) * window)
        .map(|r| WindowSpan { frames: r.clone(), owned: r })
        .collect();
    if !frames.is_multiple_of(window) {
        spans.push(WindowSpan { frames: frames - window..frames, owned: spans.len() * window..frames });
    }
    spans
}

/// A window after outlier handling, before registration.
#[derive(Clone, Debug)]
pub struct CleanedSpan {
    /// Where it is in the take.
    pub span: WindowSpan,
    /// The markers after outlier handling.
    pub cleaned: CleanedWindow,
}

/// Outlier handling of every window of a take.
///
/// # Shapes
/// `markers` and `valid`: frame-major, `frames * marker_count` entries.
pub fn clean_take(markers: &[Vec3], valid: &[bool], marker_count: usize, settings: &Normalisation) -> Vec<CleanedSpan> {
    use rayon::prelude::*;
    let config = settings.outlier_config();
    window_spans(markers.len() / marker_count.max(1), settings.window)
        .into_par_iter()
        .map(|span| {
            let cells = span.frames.start * marker_count..span.frames.end * marker_count;
            let cleaned = clean_window(&markers[cells.clone()], &valid[cells], marker_count, &config);
            CleanedSpan { span, cleaned }
        })
        .collect()
}

/// Outlier handling of `spans` of a take, in parallel (`markers` and `valid` the whole take's,
/// frame-major).
pub fn clean_windows(
    spans: &[WindowSpan],
    markers: &[Vec3],
    valid: &[bool],
    marker_count: usize,
    config: &OutlierConfig,
) -> Vec<CleanedWindow> {
    use rayon::prelude::*;
    spans
        .par_iter()
        .map(|span| {
            let cells = span.frames.start * marker_count..span.frames.end * marker_count;
            clean_window(&markers[cells.clone()], &valid[cells], marker_count, config)
        })
        .collect()
}

/// A window in the local frame a network sees.
#[derive(Clone, Debug)]
pub struct LocalSpan {
    /// Where it is in the take, and its markers after outlier handling (global).
    pub cleaned: CleanedSpan,
    /// The registered window.
    pub local: NormalisedWindow,
}

/// What R2 needs that R0 and R1 do not.
#[derive(Clone, Copy)]
pub struct RegistrationInputs<'m> {
    /// The rest layout of the reference markers.
    pub layout: &'m ReferenceLayout,
    /// F_MR, required for R2.
    pub reliability: Option<&'m dyn ReliabilityModel>,
}

/// Registers the cleaned windows of one take, in order.
///
/// # Errors
/// R2 without a reliability model.
pub fn register_take(
    windows: Vec<CleanedSpan>,
    marker_count: usize,
    strategy: RegistrationStrategy,
    inputs: RegistrationInputs,
) -> Result<Vec<LocalSpan>, MissingReliabilityModel> {
    let mut normaliser = normaliser(strategy, &inputs)?;
    Ok(windows
        .into_iter()
        .map(|cleaned| {
            let local = normaliser.normalise(&cleaned.cleaned.markers, &cleaned.cleaned.valid, marker_count);
            LocalSpan { cleaned, local }
        })
        .collect())
}

/// A normaliser registering one pass of windows, in order, by `strategy`.
///
/// # Errors
/// R2 without a reliability model.
pub fn normaliser<'m>(
    strategy: RegistrationStrategy,
    inputs: &RegistrationInputs<'m>,
) -> Result<Normaliser<'m>, MissingReliabilityModel> {
    let registration = match strategy {
        RegistrationStrategy::None => Registration::None,
        RegistrationStrategy::FirstFrame => Registration::FirstFrame,
        RegistrationStrategy::Reliable => Registration::Reliable {
            model: inputs.reliability.ok_or(MissingReliabilityModel)?,
            threshold: RELIABLE_THRESHOLD,
        },
    };
    Ok(Normaliser::new(inputs.layout.clone(), registration))
}

/// R2 was asked for without a marker-reliability model (F_MR).
#[derive(Clone, Copy, Debug, PartialEq, Eq, thiserror::Error)]
#[error("registration R2 needs a marker-reliability model (F_MR)")]
pub struct MissingReliabilityModel;

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_frame_is_owned_once() {
        for frames in [0, 1, 63, 64, 65, 128, 130, 1000] {
            let spans = window_spans(frames, 64);
            let owned: Vec<usize> = spans.iter().flat_map(|s| s.owned.clone()).collect();
            assert_eq!(owned, (0..frames).collect::<Vec<_>>(), "{frames} frames");
            for s in &spans {
                assert!(s.frames.start <= s.owned.start && s.owned.end == s.frames.end);
                assert_eq!(s.frames.len(), frames.min(64));
            }
        }
    }
}
