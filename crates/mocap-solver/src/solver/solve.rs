//! Solving raw markers with a trained MoCap-Solver: windows registered, encoded, decoded
//! and blended, then the per-frame fit ([`crate::refine`]).

use super::card::MocapSolverModel;
use super::decoder::{Decoder, INPUT_BOUND};
use super::windows::{CHUNK_WINDOWS, clean_whole_take, pass_spans, window_input};
use crate::capture::SolveOptions;
use crate::data::TakeSet;
use crate::inference::ModelError;
use crate::interface::{Animation, Solution, Solver, SuitMarkers};
use crate::model::values;
use crate::normalise::{RegistrationInputs, WindowSpan, normaliser};
use crate::refine::{Anchor, Body, MirrorPairs, Refinement, fit_take};
use crate::registration::{ReliabilityModel, RigidTransform};
use burn::prelude::*;
use mocap_core::{Joint, Motion, Quat, Skeleton, Vec3};
use mocap_synth::markerset::{Influence, skin};
use mocap_synth::shard::TakeRecord;
use rayon::prelude::*;
use std::borrow::Cow;

/// A take's poses as solved, at the model's rate: what a capture's animation is made of.
#[derive(Clone, Debug)]
pub struct SolvedPoses {
    /// Joints per frame.
    pub joints: usize,
    /// Local rotations (the root's global), frame-major.
    pub local_rotations: Vec<Quat>,
    /// Root positions.
    pub root: Vec<Vec3>,
    /// The take's skeleton offsets (constant; the mean over windows without aggregation).
    pub offsets: Vec<Vec3>,
    /// The marker configuration.
    pub configuration: Vec<Vec<Influence>>,
    /// Without aggregation and without the fit, each window's own skeleton posed and
    /// blended: global joint positions, frame-major. `None` when one skeleton poses the
    /// whole take.
    pub window_positions: Option<Vec<Vec3>>,
}

/// A take solved frame by frame, global, at the model's rate: its poses and what follows
/// from them in every frame.
#[derive(Clone, Debug)]
pub struct SolvedFrames {
    /// The poses as solved.
    pub poses: SolvedPoses,
    /// Global joint rotations, frame-major.
    pub global_rotations: Vec<Quat>,
    /// Global joint positions, frame-major (without aggregation and fit, each window's own
    /// skeleton, blended).
    pub positions: Vec<Vec3>,
    /// The clean markers, frame-major.
    pub markers: Vec<Vec3>,
}

/// Windows decoded at a time: a decoded window (its poses, its kinematics in the
/// decoder's intermediates) is a hundred times the size of its input.
pub(crate) const DECODE_WINDOWS: usize = 128;

/// Windows per network batch.
pub(crate) const BATCH_WINDOWS: usize = 128;

/// One pass's windows, registered and encoded: each window's first frame and
/// registration, and the solver's codes (skeleton, configuration, motion) by batch.
pub(crate) type EncodedPass = (Vec<(usize, RigidTransform)>, Vec<(Tensor<2>, Tensor<2>, TensorData)>);

impl MocapSolverModel {
    /// Solves markers gathered in the model's order at the model's rate (frame-major,
    /// invalid where unseen) into a skeleton, its motion and the marker configuration.
    ///
    /// # Errors
    /// If the shapes do not fit the model.
    pub fn solve_markers(
        &self,
        markers: &[Vec3],
        valid: &[bool],
    ) -> Result<(Skeleton, Motion, Vec<Vec<Influence>>), ModelError> {
        Ok(self.animation(self.solve_poses(
            Cow::Borrowed(markers),
            Cow::Borrowed(valid),
            None,
            &self.card.refinement,
        )?))
    }

    /// Solved poses as a skeleton, its motion and the marker configuration.
    pub fn animation(&self, solved: SolvedPoses) -> (Skeleton, Motion, Vec<Vec<Influence>>) {
        let joints = self
            .card
            .joint_names
            .iter()
            .zip(&self.card.joint_parents)
            .zip(&solved.offsets)
            .map(|((name, &parent), &offset)| Joint { name: name.clone(), parent, offset, end_site: None })
            .collect();
        let skeleton = Skeleton { joints };
        // Built around the solve's rotations rather than over a rest pose's: an hour-long
        // take's rotations are 80 MB.
        let translations = solved
            .root
            .iter()
            .flat_map(|&r| std::iter::once(r).chain(skeleton.joints[1..].iter().map(|j| j.offset)))
            .collect();
        let motion = Motion {
            joint_count: solved.joints,
            frame_rate: f64::from(self.card.frame_rate),
            rotations: solved.local_rotations,
            translations,
        };
        (skeleton, motion, solved.configuration)
    }

    /// [`MocapSolverModel::solve_poses`] with every frame's global joints and skinned
    /// markers worked out (for evaluation).
    ///
    /// # Errors
    /// If the shapes do not fit the model.
    pub fn solve_frames(&self, markers: &[Vec3], valid: &[bool]) -> Result<SolvedFrames, ModelError> {
        let mut solved = self.solve_poses(Cow::Borrowed(markers), Cow::Borrowed(valid), None, &self.card.refinement)?;
        let (j, frames) = (solved.joints, solved.root.len());
        let body = Body {
            parents: &self.card.joint_parents,
            offsets: &solved.offsets,
            configuration: &solved.configuration,
            pose_prior: None,
        };
        let mut global_rotations = Vec::with_capacity(frames * j);
        let mut positions = Vec::with_capacity(frames * j);
        let mut markers_out = Vec::with_capacity(frames * solved.configuration.len());
        for f in 0..frames {
            let world = body.world(&solved.local_rotations[f * j..(f + 1) * j], solved.root[f]);
            global_rotations.extend(world.iter().map(|(r, _)| *r));
            positions.extend(world.iter().map(|(_, p)| *p));
            markers_out.extend(solved.configuration.iter().map(|c| skin(c, &world)));
        }
        let positions = solved.window_positions.take().unwrap_or(positions);
        Ok(SolvedFrames { poses: solved, global_rotations, positions, markers: markers_out })
    }

    /// Solves markers into blended per-frame poses (see the module documentation), the
    /// per-take fit (`refinement`: the card's, or as a solve's options change it) on `suit`'s
    /// markers when given, else on the model's own.
    ///
    /// # Errors
    /// If the shapes do not fit the model.
    pub fn solve_poses(
        &self,
        markers: Cow<'_, [Vec3]>,
        valid: Cow<'_, [bool]>,
        suit: Option<&SuitMarkers>,
        refinement: &Refinement,
    ) -> Result<SolvedPoses, ModelError> {
        let card = &self.card;
        let shape = card.shape();
        let (m, j, t) = (shape.markers, shape.joints, shape.window);
        if markers.len() != valid.len() || !markers.len().is_multiple_of(m) || markers.is_empty() {
            return Err(ModelError::Incompatible(format!(
                "the model solves {m} markers; got {} positions and {} flags",
                markers.len(),
                valid.len()
            )));
        }
        let frames = markers.len() / m;
        // A take shorter than a window is padded with its last frame.
        let (markers, valid) = if frames < t {
            let mut mk = markers.into_owned();
            let mut vd = valid.into_owned();
            for _ in frames..t {
                mk.extend_from_within((frames - 1) * m..frames * m);
                vd.extend_from_within((frames - 1) * m..frames * m);
            }
            (Cow::Owned(mk), Cow::Owned(vd))
        } else {
            (markers, valid)
        };
        let padded = frames.max(t);
        let layout = card.layout();
        let inputs =
            RegistrationInputs { layout: &layout, reliability: Some(&self.reliability as &dyn ReliabilityModel) };
        let cleaned = clean_whole_take(&markers, &valid, m, &card.normalisation, false);
        let device = &self.device;
        let width = shape.input_width();

        // Codes of every window, registered and encoded a chunk at a time. The two passes
        // register independently (each follows its own previous window): one per core.
        let encode_pass = |(start, windows): (usize, Vec<WindowSpan>)| -> Result<EncodedPass, ModelError> {
            let mut normaliser = normaliser(card.normalisation.registration, &inputs)
                .map_err(|e| ModelError::Incompatible(e.to_string()))?;
            let (mut spans, mut batches) = (Vec::with_capacity(windows.len()), Vec::new());
            for chunk in windows.chunks(CHUNK_WINDOWS) {
                let mut features = Vec::with_capacity(chunk.len() * width);
                for span in chunk {
                    let cells = (start + span.frames.start) * m..(start + span.frames.end) * m;
                    let window = cleaned.markers(&markers, cells.clone());
                    let local = normaliser.normalise(&window, &cleaned.valid[cells.clone()], m);
                    spans.push((start + span.frames.start, local.transform));
                    features.extend(window_input(&local.markers, &cleaned.valid[cells]));
                }
                card.standardisers.input.apply(&mut features);
                // A feature (a validity flag) nearly constant in training standardises to
                // hundreds of deviations when it flips at run time: bound what the network
                // can be shown.
                features.iter_mut().for_each(|v| *v = v.clamp(-INPUT_BOUND, INPUT_BOUND));
                for batch in features.chunks(BATCH_WINDOWS * width) {
                    let rows = batch.len() / width;
                    let x = Tensor::<2>::from_data(TensorData::new(batch.to_vec(), [rows, width]), device);
                    let (zs, zc, zm) = self.nets.solver.forward(x);
                    // Motion codes wait for the whole take's skeleton and configuration
                    // codes: kept as f16, they are 50 MB an hour rather than 100.
                    batches.push((zs, zc, zm.into_data().convert::<burn::tensor::f16>()));
                }
            }
            Ok((spans, batches))
        };
        let encoded: Vec<EncodedPass> =
            pass_spans(padded, t).into_par_iter().map(encode_pass).collect::<Result<_, _>>()?;
        let (mut spans, mut batches) = (Vec::new(), Vec::new());
        for (s, b) in encoded {
            spans.extend(s);
            batches.extend(b);
        }
        drop(cleaned);
        let fit_on = match suit {
            Some(suit) => {
                drop((markers, valid));
                FitOn::Suit(suit)
            }
            None => FitOn::Inputs(markers, valid),
        };
        let n = spans.len();
        let decoder = Decoder::new(&shape, card.direct, &card.standardisers, device);
        // With aggregation, one skeleton and configuration for the take: the per-dimension
        // median of every window's codes, decoded once.
        let aggregated = card.aggregate.then(|| {
            let zs = Tensor::cat(batches.iter().map(|b| b.0.clone()).collect(), 0);
            let zc = Tensor::cat(batches.iter().map(|b| b.1.clone()).collect(), 0);
            decoder.static_parts(&self.nets, median_rows(zs, n), median_rows(zc, n))
        });
        let refined = refinement.iterations > 0;
        // With one skeleton per take or a fit, joint positions follow from the final poses;
        // only per-window skeletons need their windows' positions blended.
        let blend_positions = !(card.aggregate || refined);

        // Decode and blend windows in global coordinates, a chunk at a time. A rotation
        // joins its frame's sum on the sum's side of the quaternion double cover.
        let weight = |k: usize| (k.min(t - 1 - k) + 1) as f32;
        let mut rot_acc = vec![glam::Vec4::ZERO; padded * j];
        let mut root_acc = vec![Vec3::ZERO; padded];
        let mut pos_acc = vec![Vec3::ZERO; if blend_positions { padded * j } else { 0 }];
        let mut w_acc = vec![0.0f32; padded];
        let (offset_width, config_width) = (3 * j, 3 * m * shape.slots);
        let (mut offset_sum, mut config_sum) = (vec![0.0f32; offset_width], vec![0.0f32; config_width]);
        let per_chunk = DECODE_WINDOWS.div_ceil(BATCH_WINDOWS);
        let mut first_window = 0;
        // Codes are dropped as they are decoded: a take's motion codes are a hundred
        // megabytes an hour, and the blended poses grow as they go.
        let mut codes = batches.into_iter();
        loop {
            let group: Vec<_> = codes.by_ref().take(per_chunk).collect();
            if group.is_empty() {
                break;
            }
            let zm = Tensor::cat(
                group.iter().map(|b| Tensor::<2>::from_data(b.2.clone().convert::<f32>(), device)).collect(),
                0,
            );
            let rows = zm.dims()[0];
            let (skel_std, conf_std) = match &aggregated {
                Some((skel, conf)) => (skel.clone().repeat_dim(0, rows), conf.clone().repeat_dim(0, rows)),
                None => decoder.static_parts(
                    &self.nets,
                    Tensor::cat(group.iter().map(|b| b.0.clone()).collect(), 0),
                    Tensor::cat(group.iter().map(|b| b.1.clone()).collect(), 0),
                ),
            };
            let d = decoder.decode(&self.nets, skel_std, conf_std, zm);
            let local_positions = if blend_positions { values(decoder.kinematics(&d).1) } else { Vec::new() };
            let local = values(d.local.clone());
            let root = values(d.root.clone());
            for (sum, row) in
                [(&mut offset_sum, values(d.offsets.clone())), (&mut config_sum, values(d.config.clone()))]
            {
                let width = sum.len();
                for (k, v) in row.iter().enumerate() {
                    sum[k % width] += v;
                }
            }
            for (wi, (start, transform)) in spans[first_window..first_window + rows].iter().enumerate() {
                let inverse = transform.inverse();
                for k in 0..t {
                    let f = start + k;
                    let w = weight(k);
                    let row = wi * t + k;
                    for joint in 0..j {
                        let q4 = &local[(row * j + joint) * 4..(row * j + joint) * 4 + 4];
                        let mut q = Quat::from_xyzw(q4[0], q4[1], q4[2], q4[3]).normalize();
                        if joint == 0 {
                            q = inverse.apply_rotation(q);
                        }
                        let cell = f * j + joint;
                        let q = glam::Vec4::from(q);
                        let side = if rot_acc[cell].dot(q) < 0.0 { -w } else { w };
                        rot_acc[cell] += q * side;
                        if blend_positions {
                            let p = &local_positions[(row * j + joint) * 3..(row * j + joint) * 3 + 3];
                            pos_acc[cell] += inverse.apply(Vec3::new(p[0], p[1], p[2])) * w;
                        }
                    }
                    root_acc[f] += inverse.apply(Vec3::new(root[row * 3], root[row * 3 + 1], root[row * 3 + 2])) * w;
                    w_acc[f] += w;
                }
            }
            first_window += rows;
        }
        // Collected into the sums' own allocation (a Vec4 and a Quat have one layout).
        let mut local_rotations: Vec<Quat> =
            rot_acc.into_iter().take(frames * j).map(|v| Quat::from_vec4(v).normalize()).collect();
        let mut root: Vec<Vec3> = root_acc.iter().zip(&w_acc).take(frames).map(|(p, &w)| *p / w.max(1e-6)).collect();
        let window_positions = blend_positions
            .then(|| (0..frames * j).map(|c| pos_acc[c] / w_acc[c / j].max(1e-6)).collect::<Vec<Vec3>>());

        // The take's skeleton and configuration: the aggregated one, or the mean over windows.
        let mean =
            |sum: &[f32]| -> Vec<Vec3> { sum.chunks(3).map(|c| Vec3::new(c[0], c[1], c[2]) / n as f32).collect() };
        let mut offsets = mean(&offset_sum);
        offsets[0] = Vec3::ZERO;
        let conf = mean(&config_sum);
        let configuration: Vec<Vec<Influence>> = (0..m)
            .map(|marker| {
                (0..shape.slots)
                    .filter(|&k| card.skin.weights[marker * shape.slots + k] > 0.0)
                    .map(|k| Influence {
                        joint: card.skin.joints[marker * shape.slots + k],
                        weight: card.skin.weights[marker * shape.slots + k],
                        offset: conf[marker * shape.slots + k],
                    })
                    .collect()
            })
            .collect();
        let (configuration, placed, markers, valid) = match &fit_on {
            FitOn::Suit(suit) => {
                let (start, placed) = suit.start(&configuration);
                (start, placed, &suit.markers[..], &suit.valid[..])
            }
            FitOn::Inputs(markers, valid) => {
                (configuration, vec![true; m], &markers[..frames * m], &valid[..frames * m])
            }
        };
        // Anchors on the model's own suit only: another suit's markers stand for the model's
        // at about their places, not at them (Walk1's Motion Analysis markers anchored so
        // lost every frame).
        let anchors = match &fit_on {
            FitOn::Inputs(..) if refinement.anchor_prior > 0.0 => {
                anchors(&card.marker_names, &card.joint_names, refinement.anchor_limb_roots)
            }
            _ => Vec::new(),
        };
        let (offsets, configuration) = fit_take(
            &card.joint_parents,
            card.pose_prior.as_ref(),
            offsets,
            configuration,
            &mut local_rotations,
            &mut root,
            markers,
            valid,
            &placed,
            &anchors,
            &MirrorPairs::by_name(&card.joint_names),
            refinement,
        );
        Ok(SolvedPoses { joints: j, local_rotations, root, offsets, configuration, window_positions })
    }
}

/// The anchors of the model's markers ([`Anchor`]): `cmu41`'s, as measured on a Vicon solve,
/// those from where a limb starts only if `limb_roots`; none for a model trained on another
/// suit, whose markers may share `cmu41`'s names but not their places (the production suit's
/// LSHN sits 175 mm from cmu41's).
fn anchors(model_markers: &[String], joints: &[String], limb_roots: bool) -> Vec<Anchor> {
    let rig = mocap_synth::rig::Rig::body24();
    if !mocap_synth::markerset::MarkerSet::cmu41().has_markers(model_markers) {
        return Vec::new();
    }
    mocap_synth::markerset::MarkerSet::cmu41_anchors()
        .into_iter()
        .filter(|a| limb_roots || !a.limb_root)
        .filter_map(|a| {
            let joint = |rig_joint: usize| joints.iter().position(|j| *j == rig.joints()[rig_joint].name);
            Some(Anchor {
                marker: model_markers.iter().position(|m| *m == a.marker)?,
                joint: joint(a.joint)?,
                offset: a.offset,
                scaled_by: a.scaled_by.and_then(|(bone, measured)| Some((joint(bone)?, measured))),
            })
        })
        .collect()
}

/// What the per-take fit works on: the model's inputs, or a suit's own markers (the inputs
/// then go once encoded: a suit's solve need not hold both).
enum FitOn<'a> {
    Inputs(Cow<'a, [Vec3]>, Cow<'a, [bool]>),
    Suit(&'a SuitMarkers),
}

/// The per-column median of the first `n` rows, as one row.
pub(crate) fn median_rows(x: Tensor<2>, n: usize) -> Tensor<2> {
    let [_, width] = x.dims();
    let device = x.device();
    let v = values(x);
    let median: Vec<f32> = (0..width)
        .map(|k| {
            let mut col: Vec<f32> = (0..n).map(|r| v[r * width + k]).collect();
            col.sort_by(f32::total_cmp);
            col[col.len() / 2]
        })
        .collect();
    Tensor::from_data(TensorData::new(median, [1, width]), &device)
}

impl Solver for MocapSolverModel {
    fn marker_names(&self) -> &[String] {
        &self.card.marker_names
    }

    fn joint_names(&self) -> &[String] {
        &self.card.joint_names
    }

    fn reference_markers(&self) -> &[usize] {
        &self.card.reference_markers
    }

    fn frame_rate(&self) -> f32 {
        self.card.frame_rate
    }

    /// Raw markers only; `options` change nothing (overlapping windows are blended instead
    /// of smoothed).
    fn solve_animation(
        &self,
        markers: Vec<Vec3>,
        valid: Vec<bool>,
        options: &SolveOptions,
    ) -> Result<Animation, ModelError> {
        // The markers go before the motion is built: an hour of each is 100 MB.
        let refinement = options.refinement(self.card.refinement);
        let poses = self.solve_poses(Cow::Owned(markers), Cow::Owned(valid), None, &refinement)?;
        Ok(self.animation(poses))
    }

    /// The per-take fit on the suit's markers, each placed from the take.
    fn solve_suit(
        &self,
        markers: Vec<Vec3>,
        valid: Vec<bool>,
        suit: SuitMarkers,
        options: &SolveOptions,
    ) -> Result<Animation, ModelError> {
        let refinement = options.refinement(self.card.refinement);
        let poses = self.solve_poses(Cow::Owned(markers), Cow::Owned(valid), Some(&suit), &refinement)?;
        drop(suit);
        Ok(self.animation(poses))
    }

    fn solve_synthetic(
        &self,
        _: &TakeSet,
        _: &TakeRecord,
        raw: &[Vec3],
        valid: &[bool],
    ) -> Result<Solution, ModelError> {
        let solved = self.solve_frames(raw, valid)?;
        Ok(Solution { rotations: solved.global_rotations, positions: solved.positions, markers: Some(solved.markers) })
    }

    fn inputs(&self) -> &'static str {
        "raw markers only"
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use mocap_synth::markerset::MarkerSet;

    #[test]
    fn only_a_model_of_cmu41_markers_is_anchored_at_cmu41_places() {
        let rig = mocap_synth::rig::Rig::body24();
        let joints: Vec<String> = rig.joints().iter().map(|j| j.name.clone()).collect();
        let cmu41: Vec<String> = MarkerSet::cmu41().markers.into_iter().map(|m| m.name).collect();
        assert!(!anchors(&cmu41, &joints, false).is_empty());
        // A model trained on the production suit: LSHN is one of its names, 175 mm from
        // cmu41's LSHN.
        let production: Vec<String> = MarkerSet::shipped()
            .into_iter()
            .find(|s| s.name == "production53")
            .unwrap()
            .markers
            .into_iter()
            .map(|m| m.name)
            .collect();
        assert!(production.contains(&"LSHN".to_string()));
        assert!(anchors(&production, &joints, false).is_empty());
    }
}
