//! Training MoCap-Solver: F_MR, then the three encoders and the solver, each by one generic
//! loop that checkpoints and resumes.

use super::card::{KIND, MocapSolverModel, Networks, Shape, SolverCard, Standardisers};
use super::decoder::{
    BETA, CM, Decoder, INPUT_BOUND, SOLVER_WEIGHT_DECAY, every_frame, part_weights, rows, weighted_smooth_l1,
};
use super::recipe::{SolverStage, SolverTraining, SolverTrainingReport, StageReport};
use super::windows::{Windows, clean_passes, skin_layout, take_windows};
use crate::data::{TakeSet, reliability_examples};
use crate::encoders::{ConfigAe, MotionAe, SkeletonAe, SolverNet};
use crate::inference::{ModelError, Network, ReliabilityNet};
use crate::io::{create_dir, load_checkpoint, save_checkpoint};
use crate::kinematics::{SkinLayout, rest_positions};
use crate::model::{Standardiser, values};
use crate::normalise::{CleanedSpan, RegistrationInputs};
use crate::pose_prior::PosePrior;
use crate::refine::Refinement;
use crate::registration::ReliabilityModel;
use crate::training::{Progress, SplitMix, TrainReport, TrainingConfig, onto_device, train_reliability};
use burn::optim::decay::WeightDecayConfig;
use burn::optim::{AdamConfig, GradientsParams};
use burn::prelude::*;
use mocap_synth::shard::Split;
use rayon::prelude::*;
use std::path::{Path, PathBuf};
use std::time::Instant;

/// A generic training loop (Adam, exponential learning-rate decay by steps or time) over
/// examples `0..count`; `step_loss` gives the loss of a minibatch. Saves the module to
/// `checkpoint` every `checkpoint_seconds`, and resumes from it (with the step count in
/// its `.json`) when present.
#[allow(clippy::too_many_arguments)]
pub(crate) fn fit<M: Module>(
    mut model: M,
    count: usize,
    config: &TrainingConfig,
    checkpoint: Option<&Path>,
    stage: SolverStage,
    progress: &mut dyn FnMut(SolverStage, Option<Progress>),
    weight_decay: Option<f32>,
    step_loss: &dyn Fn(&M, &[usize], &mut SplitMix) -> Tensor<1>,
) -> Result<(M, TrainReport, bool), ModelError> {
    let mut optimizer = AdamConfig::new().with_weight_decay(weight_decay.map(WeightDecayConfig::new)).init();
    let mut rng = SplitMix(config.seed ^ 0xC0DE ^ stage.name().len() as u64);
    let mut report = TrainReport { parameters: model.num_params(), ..Default::default() };
    let mut first = 1;
    let mut resumed = false;
    let mut elapsed_before = 0.0;
    if let Some(path) = checkpoint
        && let Some((step, seconds)) = load_checkpoint(&mut model, path)
    {
        first = step + 1;
        elapsed_before = seconds;
        resumed = true;
    }
    let start = Instant::now();
    let mut last_save = Instant::now();
    let (mut acc, mut acc_n) = (0.0f32, 0usize);
    let mut steps_done = first - 1;
    for step in first..=config.steps {
        let seconds = elapsed_before + start.elapsed().as_secs_f64();
        let budget = if config.max_seconds > 0.0 { seconds / config.max_seconds } else { 0.0 };
        let done = ((step - 1) as f64 / config.steps as f64).max(budget);
        if done >= 1.0 {
            break;
        }
        let lr = config.learning_rate * (config.final_learning_rate / config.learning_rate).powf(done);
        let batch: Vec<usize> =
            (0..config.batch_size.min(count)).map(|_| (rng.next() % count as u64) as usize).collect();
        let loss = step_loss(&model, &batch, &mut rng);
        acc += values(loss.clone().detach())[0];
        acc_n += 1;
        let grads = GradientsParams::from_grads(loss.backward(), &model);
        model = optimizer.step(lr, model, grads);
        steps_done = step;
        if step % config.log_every.max(1) == 0 {
            report.losses.push((step, acc / acc_n as f32));
            progress(stage, Some(Progress { step, done, loss: acc / acc_n as f32 }));
            (acc, acc_n) = (0.0, 0);
        }
        if let Some(path) = checkpoint
            && last_save.elapsed().as_secs() >= 120
        {
            save_checkpoint(&model, path, step, elapsed_before + start.elapsed().as_secs_f64())?;
            last_save = Instant::now();
        }
    }
    if acc_n > 0 {
        report.losses.push((steps_done, acc / acc_n as f32));
    }
    report.seconds = (elapsed_before + start.elapsed().as_secs_f64()) as f32;
    report.steps = steps_done;
    report.step_ms = 1000.0 * start.elapsed().as_secs_f32() / (steps_done + 1 - first).max(1) as f32;
    if let Some(path) = checkpoint {
        // A finished stage: a step past the end, so a resume skips it.
        save_checkpoint(&model, path, usize::MAX / 2, f64::from(report.seconds))?;
    }
    Ok((model, report, resumed))
}

/// Trains F_MR, the three encoders and the solver on the training takes of `set`, on
/// `recipe.device`. With `checkpoints`, each stage is saved there as it goes (every two minutes and when it
/// ends) and a later call with the same folder resumes where the last one stopped.
///
/// # Errors
/// If there are no training takes, the build lacks the device's backend or a checkpoint
/// cannot be written.
pub fn train_mocap_solver(
    set: &TakeSet,
    recipe: &SolverTraining,
    checkpoints: Option<&Path>,
    progress: &mut dyn FnMut(SolverStage, Option<Progress>),
) -> Result<(MocapSolverModel, SolverTrainingReport), ModelError> {
    train_mocap_solver_with(set, recipe, checkpoints, None, progress)
}

/// [`train_mocap_solver`] with F_MR given (`reliability`: trained already, e.g. shared by
/// the ablations' variants) or trained (`None`).
///
/// # Errors
/// If there are no training takes, the build lacks the device's backend or a checkpoint
/// cannot be written.
pub fn train_mocap_solver_with(
    set: &TakeSet,
    recipe: &SolverTraining,
    checkpoints: Option<&Path>,
    reliability: Option<ReliabilityNet>,
    progress: &mut dyn FnMut(SolverStage, Option<Progress>),
) -> Result<(MocapSolverModel, SolverTrainingReport), ModelError> {
    let device = recipe.device.autodiff_device()?;
    let mut takes = set.split(Split::Train);
    if takes.is_empty() {
        return Err(ModelError::Incompatible("the data holds no training takes".into()));
    }
    // A take shorter than a window makes no whole training window.
    takes.retain(|t| t.frames() >= recipe.normalisation.window);
    if takes.is_empty() {
        return Err(ModelError::Incompatible(format!(
            "no training take has {} frames (a window)",
            recipe.normalisation.window
        )));
    }
    if recipe.max_takes > 0 && recipe.max_takes < takes.len() {
        let step = takes.len() as f64 / recipe.max_takes as f64;
        takes = (0..recipe.max_takes).map(|k| takes[(k as f64 * step) as usize]).collect();
    }
    if let Some(dir) = checkpoints {
        create_dir(dir)?;
    }
    let checkpoint = |stage: SolverStage| checkpoints.map(|d| d.join(stage.name()));
    let normalisation = recipe.normalisation;
    let start = Instant::now();
    let mut report = SolverTrainingReport { takes: takes.len(), ..Default::default() };

    // Outlier handling of both passes of every take, once: F_MR learns from the first
    // pass (as the baseline's F_MR learns from its windows), then both are registered.
    progress(SolverStage::Cleaning, None);
    let m = set.marker_count();
    let cleaned: Vec<Vec<(usize, Vec<CleanedSpan>)>> =
        takes.par_iter().map(|take| clean_passes(&take.raw, &take.valid, m, &normalisation)).collect();
    let reliability_path = checkpoint(SolverStage::Reliability);
    let saved = match (&reliability, &reliability_path) {
        (None, Some(p)) => Network::load_if_saved(p)?.map(ReliabilityNet),
        _ => None,
    };
    let reliability = match reliability.or(saved) {
        Some(net) => net,
        None => {
            progress(SolverStage::Reliability, None);
            let first: Vec<Vec<CleanedSpan>> =
                cleaned.iter().map(|passes| passes.first().map(|p| p.1.clone()).unwrap_or_default()).collect();
            let examples = reliability_examples(set, &takes, &first, 2);
            drop(first);
            let (net, run) = train_reliability(&examples, &recipe.reliability, &device, &mut |p| {
                progress(SolverStage::Reliability, Some(p))
            });
            report.reliability = Some(run);
            if let Some(p) = &reliability_path {
                net.0.save(p)?;
            }
            net
        }
    };

    progress(SolverStage::Windows, None);
    let layout = set.reference_layout();
    let shape =
        Shape::new(&set.meta.joint_parents, set.marker_count(), skin_layout(takes[0]).slots, normalisation.window);
    if set.meta.joint_parents.first() != Some(&None) {
        return Err(ModelError::Incompatible("the rig's first joint must be its root".into()));
    }
    let inputs = RegistrationInputs { layout: &layout, reliability: Some(&reliability as &dyn ReliabilityModel) };
    let per_take: Vec<Windows> = takes
        .par_iter()
        .zip(cleaned)
        .map(|(take, passes)| take_windows(set, take, passes, &shape, &normalisation, inputs))
        .collect::<Result<_, _>>()?;
    let mut windows = Windows::default();
    per_take.into_iter().for_each(|w| windows.append(w));
    report.windows = windows.count;
    report.preparation_seconds = start.elapsed().as_secs_f32();
    if windows.count == 0 {
        return Err(ModelError::Incompatible(format!("no training take has {} frames", normalisation.window)));
    }
    let standardisers = Standardisers {
        input: Standardiser::fit(&windows.inputs, shape.input_width()),
        skeleton: Standardiser::fit(&windows.skeleton, 3 * shape.joints),
        config: Standardiser::fit(&windows.config, 3 * shape.markers * shape.slots),
        motion: Standardiser::fit(&windows.motion, shape.channels),
    };
    let cpu = Device::flex().autodiff();
    cpu.seed(recipe.solver.seed);
    let mut nets = onto_device(Networks::new(&shape, &recipe.sizes, recipe.direct, &cpu), &device);
    let trained =
        train_networks(&mut nets, &windows, &shape, &standardisers, set, recipe, &device, &checkpoint, progress)?;
    report.stages = trained;

    let card = SolverCard {
        kind: KIND.into(),
        marker_names: set.meta.marker_names.clone(),
        marker_body_parts: set.meta.marker_body_parts.clone(),
        joint_names: set.meta.joint_names.clone(),
        joint_parents: set.meta.joint_parents.clone(),
        joint_body_parts: set.meta.joint_body_parts.clone(),
        reference_markers: layout.markers.clone(),
        reference_rest: layout.rest.iter().map(|p| p.to_array()).collect(),
        normalisation,
        frame_rate: takes[0].frame_rate,
        skin: skin_layout(takes[0]),
        sizes: recipe.sizes.clone(),
        direct: recipe.direct,
        aggregate: recipe.aggregate,
        refinement: Refinement::default(),
        pose_prior: Some(PosePrior::from_takes(&set.meta.joint_parents, &set.split(Split::Train))),
        standardisers,
        training: serde_json::json!({
            "takes": report.takes,
            "windows": report.windows,
            "preparation_seconds": report.preparation_seconds,
            "device": recipe.device.name(),
            "stages": &report.stages,
            "reliability": &report.reliability,
        }),
    };
    let cpu = Device::flex();
    let nets = nets.valid().to_device(&cpu);
    Ok((MocapSolverModel { card, nets, reliability, device: cpu, defers_to_suit_models: false }, report))
}

/// The four training stages in order on the autodiff `device` (where `nets` are): encoders
/// (skipped for `direct`), then the solver through the frozen decoders.
#[allow(clippy::too_many_arguments)]
pub(crate) fn train_networks(
    nets: &mut Networks,
    w: &Windows,
    shape: &Shape,
    s: &Standardisers,
    set: &TakeSet,
    recipe: &SolverTraining,
    device: &Device,
    checkpoint: &dyn Fn(SolverStage) -> Option<PathBuf>,
    progress: &mut dyn FnMut(SolverStage, Option<Progress>),
) -> Result<Vec<StageReport>, ModelError> {
    let (j, m, t, ch) = (shape.joints, shape.markers, shape.window, shape.channels);
    let skel_w = 3 * j;
    let conf_w = 3 * m * shape.slots;
    let joint_weights = part_weights(&set.meta.joint_body_parts, 3, device);
    let marker_weights = part_weights(&set.meta.marker_body_parts, 3, device);
    let config_weights = part_weights(&set.meta.marker_body_parts, 3 * shape.slots, device);
    // Motion channels weighted by their joint's part.
    let motion_parts: Vec<u8> = (0..j)
        .flat_map(|joint| std::iter::repeat_n(set.meta.joint_body_parts[joint], if joint == 0 { 7 } else { 4 }))
        .collect();
    let motion_weights = part_weights(&motion_parts, 1, device);
    let standardised = |values: &[f32], st: &Standardiser| {
        let mut v = values.to_vec();
        st.apply(&mut v);
        v
    };
    let skel_std = standardised(&w.skeleton, &s.skeleton);
    let conf_std = standardised(&w.config, &s.config);
    let motion_std = standardised(&w.motion, &s.motion);
    let mut input_std = standardised(&w.inputs, &s.input);
    input_std.iter_mut().for_each(|v| *v = v.clamp(-INPUT_BOUND, INPUT_BOUND));
    let decoder = Decoder::new(shape, recipe.direct, s, device);
    let skin = skin_layout_of(set, shape);
    let mut reports = Vec::new();

    // Real offsets of a batch with the augmentation of the skeleton and configuration
    // stages: the whole body scaled by U(0.92, 1.08) and each bone by U(0.97, 1.03), marker
    // offsets moved by U(-5, 5) mm (the training set holds few distinct bodies and suits).
    let augment = |batch: &[usize], rng: &mut SplitMix| -> (Vec<f32>, Vec<f32>) {
        let mut skel = Vec::with_capacity(batch.len() * skel_w);
        let mut conf = Vec::with_capacity(batch.len() * conf_w);
        let mut u = |lo: f32, hi: f32| lo + (hi - lo) * ((rng.next() >> 40) as f32 / (1u64 << 24) as f32);
        for &i in batch {
            let body = u(0.92, 1.08);
            for b in 0..j {
                let f = body * u(0.97, 1.03);
                skel.extend(w.skeleton[i * skel_w + 3 * b..i * skel_w + 3 * b + 3].iter().map(|v| v * f));
            }
            conf.extend(
                w.config[i * conf_w..(i + 1) * conf_w]
                    .iter()
                    .map(|&v| if v == 0.0 { 0.0 } else { v + u(-0.005, 0.005) }),
            );
        }
        (skel, conf)
    };
    let to_std = |mut v: Vec<f32>, st: &Standardiser, width: usize| {
        st.apply(&mut v);
        let n = v.len() / width;
        Tensor::<2>::from_data(TensorData::new(v, [n, width]), device)
    };

    if !recipe.direct {
        // (3-1) the template skeleton: offsets and rest joint positions.
        let (model, run, resumed) = fit(
            nets.skeleton.clone(),
            w.count,
            &recipe.skeleton,
            checkpoint(SolverStage::SkeletonAe).as_deref(),
            SolverStage::SkeletonAe,
            progress,
            None,
            &|ae: &SkeletonAe, batch, rng| {
                let (skel, _) = augment(batch, rng);
                let x = to_std(skel, &s.skeleton, skel_w);
                let y = ae.decode(ae.encode(x.clone()));
                let n = batch.len();
                let real = |v: Tensor<2>| decoder.skeleton.invert(v).reshape([n, j, 3]);
                let (ry, rx) = (real(y), real(x));
                let rest = |o: Tensor<3>| rest_positions(o, &shape.parents).reshape([n, skel_w]) * CM;
                weighted_smooth_l1(
                    ry.clone().reshape([n, skel_w]) * CM,
                    rx.clone().reshape([n, skel_w]) * CM,
                    &joint_weights,
                    BETA,
                ) + weighted_smooth_l1(rest(ry), rest(rx), &joint_weights, BETA)
            },
        )?;
        nets.skeleton = model;
        reports.push(StageReport { stage: "skeleton".into(), run, resumed });

        // (3-3) the marker configuration: beta3 : beta4 = 1 : 2 on offsets and rest markers.
        let skeleton_ae = nets.skeleton.clone();
        let (model, run, resumed) = fit(
            nets.config.clone(),
            w.count,
            &recipe.config,
            checkpoint(SolverStage::ConfigAe).as_deref(),
            SolverStage::ConfigAe,
            progress,
            None,
            &|ae: &ConfigAe, batch, rng| {
                let (skel, conf) = augment(batch, rng);
                let n = batch.len();
                let skel_x = to_std(skel, &s.skeleton, skel_w);
                let conf_x = to_std(conf, &s.config, conf_w);
                let skel_rec = skeleton_ae.decode(skeleton_ae.encode(skel_x.clone())).detach();
                let y = ae.decode(ae.encode(conf_x.clone(), skel_rec.clone()), skel_rec);
                let real = |v: Tensor<2>| decoder.config.invert(v).reshape([n, m, shape.slots, 3]);
                let (ry, rx) = (real(y), real(conf_x));
                let rest = rest_positions(decoder.skeleton.invert(skel_x).reshape([n, j, 3]), &shape.parents);
                let markers = |c: Tensor<4>| skin.skin_rest(rest.clone(), c).reshape([n, 3 * m]) * CM;
                weighted_smooth_l1(
                    ry.clone().reshape([n, conf_w]) * CM,
                    rx.clone().reshape([n, conf_w]) * CM,
                    &config_weights,
                    BETA,
                ) + weighted_smooth_l1(markers(ry), markers(rx), &marker_weights, BETA) * 2.0
            },
        )?;
        nets.config = model;
        reports.push(StageReport { stage: "config".into(), run, resumed });

        // (3-2) the motion: beta1 : beta2 = 1 : 100 on standardised motion and FK joint
        // positions in metres (1 : 1 in centimetres); fed with the true skeleton.
        let (model, run, resumed) = fit(
            nets.motion.clone(),
            w.count,
            &recipe.motion,
            checkpoint(SolverStage::MotionAe).as_deref(),
            SolverStage::MotionAe,
            progress,
            None,
            &|ae: &MotionAe, batch, rng| {
                let n = batch.len();
                let mut x = rows(&motion_std, t * ch, batch, device).reshape([n, t, ch]);
                // Time reversal with probability 0.5, as the released code augments.
                if rng.next() % 2 == 0 {
                    x = x.flip([1]);
                }
                let skel = rows(&skel_std, skel_w, batch, device);
                // The motion stage has no configuration: zeros of its width.
                let conf_none = Tensor::<2>::zeros([n, conf_w], device);
                let y = ae.decode(ae.encode(x.clone().swap_dims(1, 2)), skel.clone(), t).swap_dims(1, 2);
                let d_y = decoder.real(skel.clone(), conf_none.clone(), y.clone());
                let d_x = decoder.real(skel, conf_none, x.clone());
                let (_, py) = decoder.kinematics_every(&d_y, KINEMATIC_STRIDE);
                let (_, px) = decoder.kinematics_every(&d_x, KINEMATIC_STRIDE);
                let k = n * t / KINEMATIC_STRIDE;
                weighted_smooth_l1(y.reshape([n * t, ch]), x.reshape([n * t, ch]), &motion_weights, BETA)
                    + weighted_smooth_l1(
                        py.reshape([k, skel_w]) * CM,
                        px.detach().reshape([k, skel_w]) * CM,
                        &joint_weights,
                        BETA,
                    )
            },
        )?;
        nets.motion = model;
        reports.push(StageReport { stage: "motion".into(), run, resumed });
    }

    // (3-4) the solver through the frozen decoders: alpha 1 : 3 : 4 : 8 on markers,
    // configuration, skeleton and motion, plus the joint positions (as the released code),
    // weighted like the markers; gamma ||Psi|| as Adam's L2 weight decay. The decoders are
    // frozen: gradients pass through them, but only the solver's parameters are stepped.
    let (skeleton_ae, config_ae, motion_ae) = (nets.skeleton.clone(), nets.config.clone(), nets.motion.clone());
    let (model, run, resumed) = fit(
        nets.solver.clone(),
        w.count,
        &recipe.solver,
        checkpoint(SolverStage::Solver).as_deref(),
        SolverStage::Solver,
        progress,
        Some(SOLVER_WEIGHT_DECAY),
        &|solver: &SolverNet, batch, _| {
            let n = batch.len();
            let x = rows(&input_std, shape.input_width(), batch, device);
            let (zs, zc, zm) = solver.forward(x);
            let decoders = Networks {
                skeleton: skeleton_ae.clone(),
                config: config_ae.clone(),
                motion: motion_ae.clone(),
                solver: solver.clone(),
            };
            let (skel, conf) = decoder.static_parts(&decoders, zs, zc);
            let d = decoder.decode(&decoders, skel, conf, zm);
            let (rot, pos) = decoder.kinematics_every(&d, KINEMATIC_STRIDE);
            let k = t / KINEMATIC_STRIDE;
            let config = d.config.clone().unsqueeze_dim::<5>(1).repeat_dim(1, k).reshape([n * k, m, shape.slots, 3]);
            let markers = skin.skin(rot, pos.clone(), config).reshape([n * k, 3 * m]) * CM;
            let every = |v: &[f32], width: usize| {
                every_frame(rows(v, t * width, batch, device).reshape([n * t, width, 1]), t, KINEMATIC_STRIDE)
                    .reshape([n * k, width])
                    * CM
            };
            let (clean, joints) = (every(&w.clean, 3 * m), every(&w.joints, 3 * j));
            let motion = rows(&motion_std, t * ch, batch, device).reshape([n * t, ch]);
            let skel_t = rows(&skel_std, skel_w, batch, device);
            let conf_t = rows(&conf_std, conf_w, batch, device);
            let real_skel = |v: Tensor<2>| decoder.skeleton.invert(v) * CM;
            let real_conf = |v: Tensor<2>| decoder.config.invert(v) * CM;
            weighted_smooth_l1(markers, clean, &marker_weights, BETA)
                + weighted_smooth_l1(pos.reshape([n * k, 3 * j]) * CM, joints, &joint_weights, BETA)
                + weighted_smooth_l1(real_conf(d.config_std), real_conf(conf_t), &config_weights, BETA) * 3.0
                + weighted_smooth_l1(real_skel(d.skeleton_std), real_skel(skel_t), &joint_weights, BETA) * 4.0
                + weighted_smooth_l1(d.motion_std.reshape([n * t, ch]), motion, &motion_weights, BETA) * 8.0
        },
    )?;
    nets.solver = model;
    reports.push(StageReport { stage: "solver".into(), run, resumed });
    Ok(reports)
}

/// Marker and joint losses are taken on every this-many frames of a window: forward
/// kinematics and skinning are most of a training step's small tensor operations, and
/// neighbouring frames add little (the motion term covers every frame).
pub(crate) const KINEMATIC_STRIDE: usize = 4;

pub(crate) fn skin_layout_of(set: &TakeSet, shape: &Shape) -> SkinLayout {
    set.takes.first().map(skin_layout).unwrap_or(SkinLayout { slots: shape.slots, joints: vec![], weights: vec![] })
}
