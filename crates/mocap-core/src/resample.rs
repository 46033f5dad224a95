//! Changing the frame rate of takes and motions (the CLI's `--fps`).
//!
//! Frames are instants `i / rate` from the start; the new frames cover the same span
//! (up to the last old frame) and are interpolated between the two old frames around
//! them: linearly for positions and analog samples, by slerp for rotations.

use crate::skeleton::Motion;
use crate::take::MarkerTake;
use glam::{Quat, Vec3};

/// For a new frame index, the old frame before it and the weight of the one after.
fn source(frame: usize, old_rate: f64, new_rate: f64, old_frames: usize) -> (usize, f32) {
    let t = frame as f64 / new_rate * old_rate;
    let i = (t.floor() as usize).min(old_frames.saturating_sub(1));
    let a = (t - i as f64).clamp(0.0, 1.0) as f32;
    (i, if i + 1 < old_frames { a } else { 0.0 })
}

/// Number of frames at `new_rate` spanning `old_frames` frames at `old_rate`.
fn frame_count(old_frames: usize, old_rate: f64, new_rate: f64) -> usize {
    if old_frames == 0 {
        return 0;
    }
    // The epsilon keeps 120 -> 60 Hz from losing the last frame to rounding.
    ((old_frames - 1) as f64 / old_rate * new_rate + 1e-6).floor() as usize + 1
}

impl MarkerTake {
    /// This take at another frame rate. A resampled position is valid only where both
    /// old frames around it are (or it falls on a valid one). Analog channels keep their
    /// samples per frame, so their rate scales with the frame rate.
    pub fn resampled(&self, rate: f64) -> MarkerTake {
        assert!(rate > 0.0 && self.frame_rate > 0.0, "frame rates must be positive");
        let n = self.marker_count();
        let frames = frame_count(self.frame_count(), self.frame_rate, rate);
        let mut out = MarkerTake { frame_rate: rate, ..MarkerTake::new(rate, self.labels.clone(), frames) };
        out.first_frame = self.first_frame;
        out.descriptions = self.descriptions.clone();
        out.events = self.events.clone();
        out.source = self.source;
        out.declared = self.declared;
        out.parameters = self.parameters.clone();
        for f in 0..frames {
            let (i, a) = source(f, self.frame_rate, rate, self.frame_count());
            for m in 0..n {
                let (k0, k1) = (i * n + m, (i + (a > 0.0) as usize) * n + m);
                let k = f * n + m;
                if self.valid[k0] && self.valid[k1] {
                    out.positions[k] = self.positions[k0].lerp(self.positions[k1], a);
                    out.valid[k] = true;
                    out.residuals[k] = self.residuals[k0] + (self.residuals[k1] - self.residuals[k0]) * a;
                    out.camera_masks[k] = self.camera_masks[k0] | self.camera_masks[k1];
                }
            }
        }
        self.analog_resampled(&mut out, frames, rate);
        out
    }

    /// The points of `columns` (frame-major; `None`: never valid) at another frame rate,
    /// each with whether it is valid, as [`MarkerTake::resampled`] would give them: without
    /// the rest of a resampled take, which for an hour-long one is hundreds of megabytes.
    /// An invalid point is zero.
    pub fn resampled_columns(&self, rate: f64, columns: &[Option<usize>]) -> (Vec<glam::Vec3>, Vec<bool>) {
        assert!(rate > 0.0 && self.frame_rate > 0.0, "frame rates must be positive");
        let n = self.marker_count();
        let frames = frame_count(self.frame_count(), self.frame_rate, rate);
        let mut points = Vec::with_capacity(frames * columns.len());
        let mut valid = Vec::with_capacity(frames * columns.len());
        for f in 0..frames {
            let (i, a) = source(f, self.frame_rate, rate, self.frame_count());
            for column in columns {
                let point = column.and_then(|m| {
                    let (k0, k1) = (i * n + m, (i + (a > 0.0) as usize) * n + m);
                    (self.valid[k0] && self.valid[k1]).then(|| self.positions[k0].lerp(self.positions[k1], a))
                });
                valid.push(point.is_some());
                points.push(point.unwrap_or(glam::Vec3::ZERO));
            }
        }
        (points, valid)
    }

    /// `out`'s analog channels: this take's, their samples per frame kept.
    fn analog_resampled(&self, out: &mut MarkerTake, frames: usize, rate: f64) {
        let a = &self.analog;
        if !a.channels.is_empty() && a.sample_count > 0 {
            let per_frame = (a.rate / self.frame_rate).round().max(1.0);
            let new_rate = rate * per_frame;
            let samples = frames * per_frame as usize;
            out.analog = crate::take::Analog {
                rate: new_rate,
                channels: a.channels.clone(),
                sample_count: samples,
                values: Vec::with_capacity(samples * a.channels.len()),
                general_scale: a.general_scale,
            };
            for c in 0..a.channels.len() {
                let old = a.channel(c);
                out.analog.values.extend((0..samples).map(|s| {
                    let (i, w) = source(s, a.rate, new_rate, old.len());
                    let next = old[(i + 1).min(old.len() - 1)];
                    old[i] + (next - old[i]) * w
                }));
            }
        }
    }
}

impl Motion {
    /// This motion at another frame rate (slerp for rotations, lerp for translations).
    pub fn resampled(&self, rate: f64) -> Motion {
        let sources = self.resampling(rate);
        Motion {
            frame_rate: rate,
            joint_count: self.joint_count,
            rotations: resample_rows(&self.rotations, self.joint_count, &sources, Quat::slerp),
            translations: resample_rows(&self.translations, self.joint_count, &sources, Vec3::lerp),
        }
    }

    /// [`Motion::resampled`], giving up this motion's rotations before its translations are
    /// resampled: an hour of a 24-joint body at 120 Hz is 290 MB, and both at once more.
    pub fn into_resampled(self, rate: f64) -> Motion {
        let sources = self.resampling(rate);
        let Motion { joint_count: n, rotations, translations, .. } = self;
        let new_rotations = resample_rows(&rotations, n, &sources, Quat::slerp);
        drop(rotations);
        let new_translations = resample_rows(&translations, n, &sources, Vec3::lerp);
        Motion { frame_rate: rate, joint_count: n, rotations: new_rotations, translations: new_translations }
    }

    /// For each frame at `rate`: the old frame before it, the one after, and the weight of
    /// the one after.
    fn resampling(&self, rate: f64) -> Vec<(usize, usize, f32)> {
        assert!(rate > 0.0 && self.frame_rate > 0.0, "frame rates must be positive");
        let old_frames = self.frame_count();
        (0..frame_count(old_frames, self.frame_rate, rate))
            .map(|f| {
                let (i, a) = source(f, self.frame_rate, rate, old_frames);
                (i, (i + 1).min(old_frames - 1), a)
            })
            .collect()
    }
}

/// Rows of `n` values, each new row blended between two old ones (`sources`: old row,
/// next old row, weight of the next).
fn resample_rows<T: Copy>(
    old: &[T],
    n: usize,
    sources: &[(usize, usize, f32)],
    blend: impl Fn(T, T, f32) -> T,
) -> Vec<T> {
    let mut out = Vec::with_capacity(sources.len() * n);
    for &(i, j, a) in sources {
        out.extend((0..n).map(|k| blend(old[i * n + k], old[j * n + k], a)));
    }
    out
}

#[cfg(test)]
mod tests {
    use crate::{Joint, MarkerTake, Motion, Quat, Skeleton, Vec3};

    #[test]
    fn halving_the_rate_keeps_every_other_frame() {
        let mut take = MarkerTake::new(120.0, vec!["A".into()], 5);
        for f in 0..5 {
            take.set_position(f, 0, Vec3::splat(f as f32));
        }
        take.clear_position(3, 0);
        let half = take.resampled(60.0);
        assert_eq!(half.frame_count(), 3);
        assert_eq!(half.position(1, 0), Some(Vec3::splat(2.0)));
        assert_eq!(half.position(2, 0), Some(Vec3::splat(4.0)));
        let double = take.resampled(240.0);
        assert_eq!(double.frame_count(), 9);
        assert_eq!(double.position(1, 0), Some(Vec3::splat(0.5)));
        // Between frame 2 (valid) and frame 3 (missing): missing.
        assert_eq!(double.position(5, 0), None);
    }

    #[test]
    fn some_columns_resample_as_the_whole_take_does() {
        let mut take = MarkerTake::new(120.0, vec!["A".into(), "B".into(), "C".into()], 7);
        for f in 0..7 {
            for m in 0..3 {
                take.set_position(f, m, Vec3::new(f as f32 * 0.37, m as f32, (f * m) as f32 * 0.11));
            }
        }
        take.clear_position(3, 1);
        let columns = [Some(2), None, Some(1)];
        for rate in [60.0, 100.0, 240.0] {
            let whole = take.resampled(rate);
            let (points, valid) = take.resampled_columns(rate, &columns);
            assert_eq!(points.len(), whole.frame_count() * 3);
            for f in 0..whole.frame_count() {
                for (k, column) in columns.iter().enumerate() {
                    let want = column.and_then(|c| whole.position(f, c));
                    assert_eq!(valid[f * 3 + k].then_some(points[f * 3 + k]), want, "{rate} Hz, frame {f}, {k}");
                }
            }
        }
    }

    #[test]
    fn motions_slerp() {
        let skeleton =
            Skeleton { joints: vec![Joint { name: "root".into(), parent: None, offset: Vec3::ZERO, end_site: None }] };
        let mut m = Motion::rest(&skeleton, 30.0, 2);
        m.rotations[1] = Quat::from_rotation_z(1.0);
        m.translations[1] = Vec3::X;
        let r = m.resampled(60.0);
        assert_eq!(r.frame_count(), 3);
        assert!((r.rotations[1].angle_between(Quat::from_rotation_z(0.5))) < 1e-5);
        assert!((r.translations[1] - Vec3::new(0.5, 0.0, 0.0)).length() < 1e-6);
    }
}
