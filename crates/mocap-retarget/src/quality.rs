//! How well a retarget kept the source's motion: bone directions, foot slide, bone lengths.

use crate::pairing::Pairing;
use glam::Vec3;
use mocap_core::{Motion, Skeleton};
use rayon::prelude::*;

/// Measures of a retargeted motion against its source.
#[derive(Clone, Debug, PartialEq)]
pub struct Quality {
    /// Mean angle between each aimed target bone's world direction and its source bone's,
    /// over bones and frames, in degrees.
    pub direction_mean_deg: f64,
    /// The largest such angle, in degrees.
    pub direction_max_deg: f64,
    /// Per aimed bone (`from -> to`, target joint names), its mean angle, in degrees.
    pub per_bone_deg: Vec<(String, f64)>,
    /// Mean horizontal speed of the source's feet while they stand (each over a tenth of a
    /// second, above frame-to-frame jitter), in cm/s.
    pub source_slide_cm_s: f64,
    /// The same for the target's feet, over the same frames, in cm/s.
    pub target_slide_cm_s: f64,
    /// Frames where a foot stands, both feet counted (those whose whole speed span stands:
    /// what the slides are measured over).
    pub standing_frames: usize,
    /// The largest change of any target bone's length against its rest length, in mm.
    pub length_change_max_mm: f64,
}

impl Quality {
    /// Measures `out` (of `target`) against `motion` (of `source`), with the pairing and
    /// the source's contacts the retarget used.
    pub fn measure(
        source: &Skeleton,
        motion: &Motion,
        target: &Skeleton,
        out: &Motion,
        pairing: &Pairing,
        contacts: &[Vec<bool>; 2],
    ) -> Quality {
        let frames = motion.frame_count().min(out.frame_count());
        let rest_lengths: Vec<f32> = target.joints.iter().map(|j| j.offset.length()).collect();
        // Per frame: per-bone angles, max angle, feet world positions, max length change.
        let per_frame: Vec<(Vec<f64>, f64, [Vec3; 4], f64)> = (0..frames)
            .into_par_iter()
            .map(|f| {
                let s = motion.world_positions(source, f);
                let t = out.world_positions(target, f);
                let angles: Vec<f64> = pairing
                    .bones
                    .iter()
                    .map(|bone| {
                        let a = t[bone.target.1] - t[bone.target.0];
                        let b = s[bone.source.1] - s[bone.source.0];
                        let angle = f64::from(a.angle_between(b)).to_degrees();
                        if angle.is_finite() { angle } else { 0.0 }
                    })
                    .collect();
                let max = angles.iter().copied().fold(0.0, f64::max);
                let change = target
                    .joints
                    .iter()
                    .enumerate()
                    .filter_map(|(j, joint)| joint.parent.map(|p| (t[j].distance(t[p]) - rest_lengths[j]).abs()))
                    .fold(0.0f32, f32::max);
                let feet = [
                    s[pairing.legs[0].1[2]],
                    s[pairing.legs[1].1[2]],
                    t[pairing.legs[0].0[2]],
                    t[pairing.legs[1].0[2]],
                ];
                (angles, max, feet, f64::from(change))
            })
            .collect();
        let bones = pairing.bones.len().max(1) * frames.max(1);
        let (mut source_slide, mut target_slide, mut standing) = (0.0f64, 0.0f64, 0usize);
        let flat = |v: Vec3| v.truncate().length();
        for (side, contact) in contacts.iter().enumerate() {
            let source_track: Vec<Vec3> = per_frame.iter().map(|p| p.2[side]).collect();
            let target_track: Vec<Vec3> = per_frame.iter().map(|p| p.2[2 + side]).collect();
            // Frames whose whole speed span stands: a stand's first and last frames see the
            // foot arrive and leave.
            let span = (crate::feet::SPEED_SPAN * motion.frame_rate).round().max(1.0) as usize;
            let inside = |f: usize| f >= span && f + span < frames && contact[f - span..=f + span].iter().all(|&c| c);
            for f in (0..frames).filter(|&f| inside(f)) {
                source_slide += f64::from(crate::feet::speed(&source_track, f, motion.frame_rate, flat));
                target_slide += f64::from(crate::feet::speed(&target_track, f, motion.frame_rate, flat));
                standing += 1;
            }
        }
        let per = |v: f64| if standing > 0 { 100.0 * v / standing as f64 } else { 0.0 };
        let per_bone_deg: Vec<(String, f64)> = pairing
            .bones
            .iter()
            .enumerate()
            .map(|(b, bone)| {
                let name = format!("{} -> {}", target.joints[bone.target.0].name, target.joints[bone.target.1].name);
                (name, per_frame.iter().map(|p| p.0[b]).sum::<f64>() / frames.max(1) as f64)
            })
            .collect();
        Quality {
            direction_mean_deg: per_frame.iter().map(|p| p.0.iter().sum::<f64>()).sum::<f64>() / bones as f64,
            per_bone_deg,
            direction_max_deg: per_frame.iter().map(|p| p.1).fold(0.0, f64::max),
            source_slide_cm_s: per(source_slide),
            target_slide_cm_s: per(target_slide),
            standing_frames: standing,
            length_change_max_mm: 1e3 * per_frame.iter().map(|p| p.3).fold(0.0, f64::max),
        }
    }
}
