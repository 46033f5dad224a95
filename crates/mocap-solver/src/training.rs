/*!
The hand-written training loop of both per-frame networks (no `burn-train`: it pulls a
terminal UI and system-metric crates). Adam, minibatches drawn with a seeded generator,
inputs standardised with statistics of the training set. [`TrainDevice`] says where the
networks train: burn's CPU backend, or its wgpu or CUDA backend in a build with the crate's
`wgpu` or `cuda` feature.
*/

use crate::data::Examples;
use crate::inference::{ModelError, Network, ReliabilityNet};
use crate::model::{ResidualMlp, ResidualMlpConfig, Standardiser, matrix, values};
use burn::module::{ModuleVisitor, Param};
use burn::optim::{AdamConfig, GradientsParams};
use burn::prelude::*;
use std::time::Instant;

/// Where networks are trained. The CPU (burn-flex) is the default and what the shipped models
/// are trained and measured on; the GPU backends are compiled in by the crate's `wgpu` and
/// `cuda` features. Weights are initialised on the CPU from the seed whatever the device, and
/// trained networks come back to the CPU, where inference runs.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum TrainDevice {
    /// burn's pure-Rust CPU backend (`Device::flex()`).
    #[default]
    Cpu,
    /// burn's wgpu backend on the default adapter (Vulkan, Metal or DX12; a discrete GPU
    /// first): feature `wgpu`.
    Wgpu,
    /// burn's CUDA backend on the first CUDA device: feature `cuda`.
    Cuda,
}

impl TrainDevice {
    /// Every device, compiled in or not.
    pub const ALL: [TrainDevice; 3] = [TrainDevice::Cpu, TrainDevice::Wgpu, TrainDevice::Cuda];

    /// The name `--device` takes: `cpu`, `wgpu` or `cuda`.
    pub fn name(self) -> &'static str {
        match self {
            TrainDevice::Cpu => "cpu",
            TrainDevice::Wgpu => "wgpu",
            TrainDevice::Cuda => "cuda",
        }
    }

    /// Whether this build has the device's backend.
    pub fn compiled_in(self) -> bool {
        match self {
            TrainDevice::Cpu => true,
            TrainDevice::Wgpu => cfg!(feature = "wgpu"),
            TrainDevice::Cuda => cfg!(feature = "cuda"),
        }
    }

    /// [`Self::compiled_in`], as an error that says how to build with the backend.
    ///
    /// # Errors
    /// [`ModelError::DeviceNotBuilt`] if the build lacks the backend.
    pub fn available(self) -> Result<(), ModelError> {
        if self.compiled_in() { Ok(()) } else { Err(ModelError::DeviceNotBuilt(self)) }
    }

    /// The autodiff device to train on.
    ///
    /// # Errors
    /// [`ModelError::DeviceNotBuilt`] if the build lacks the backend.
    pub fn autodiff_device(self) -> Result<Device, ModelError> {
        let device = match self {
            TrainDevice::Cpu => Device::flex(),
            #[cfg(feature = "wgpu")]
            TrainDevice::Wgpu => Device::wgpu(burn::tensor::DeviceKind::DefaultDevice),
            #[cfg(feature = "cuda")]
            TrainDevice::Cuda => Device::cuda(0usize),
            // A backend this build lacks (no arm left with every feature on).
            #[allow(unreachable_patterns)]
            _ => return Err(ModelError::DeviceNotBuilt(self)),
        };
        Ok(device.autodiff())
    }
}

impl std::fmt::Display for TrainDevice {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

impl std::str::FromStr for TrainDevice {
    type Err = String;

    fn from_str(s: &str) -> Result<TrainDevice, String> {
        TrainDevice::ALL
            .into_iter()
            .find(|d| d.name().eq_ignore_ascii_case(s))
            .ok_or_else(|| format!("{s:?}: expected cpu, wgpu or cuda"))
    }
}

/// `model`, built on the CPU's autodiff device, on the training `device`. Its weights are
/// drawn on the CPU first, in the module's order: burn draws a lazy parameter where it is
/// first used, and one moved before that on the new device, so a seed would otherwise give
/// other weights on a GPU.
pub(crate) fn onto_device<M: Module>(model: M, device: &Device) -> M {
    struct DrawWeights;
    impl ModuleVisitor for DrawWeights {
        fn visit_float<const D: usize>(&mut self, param: &Param<Tensor<D>>) {
            param.val();
        }
    }
    model.visit(&mut DrawWeights);
    // `fork` keeps the parameters trainable where they move.
    model.fork(device)
}

/// What a network is trained to minimise.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub enum Loss {
    /// Binary cross-entropy of `sigmoid(output)` against targets in [0, 1] (F_MR).
    BinaryCrossEntropy,
    /// Mean absolute error on standardised targets (Holden 2018 trains with L1).
    L1,
}

/// Settings of a training run.
#[derive(Config, Debug)]
pub struct TrainingConfig {
    /// Hidden units per layer.
    #[config(default = 256)]
    pub hidden: usize,
    /// Residual blocks.
    #[config(default = 2)]
    pub blocks: usize,
    /// Adam learning rate at the start.
    #[config(default = 1e-3)]
    pub learning_rate: f64,
    /// Learning rate at the end: the rate decays exponentially from `learning_rate` to this
    /// over the run (by steps, or by time when the time budget ends the run first).
    #[config(default = 1e-4)]
    pub final_learning_rate: f64,
    /// Wall-clock budget in seconds: training stops after this long even if `steps` are not
    /// done (0: no budget).
    #[config(default = 0.0)]
    pub max_seconds: f64,
    /// Examples per step.
    #[config(default = 256)]
    pub batch_size: usize,
    /// Optimiser steps.
    #[config(default = 1000)]
    pub steps: usize,
    /// Seed of the initialisation and the minibatch order.
    #[config(default = 0)]
    pub seed: u64,
    /// The loss is recorded every this many steps (averaged over them).
    #[config(default = 50)]
    pub log_every: usize,
}

/// What a training run measured.
#[derive(Clone, Debug, Default, serde::Serialize)]
pub struct TrainReport {
    /// (step, mean training loss over the last `log_every` steps).
    pub losses: Vec<(usize, f32)>,
    /// Mean wall time of one optimiser step (forward, backward, update), milliseconds.
    pub step_ms: f32,
    /// Total wall time, seconds.
    pub seconds: f32,
    /// Trainable parameters.
    pub parameters: usize,
    /// Optimiser steps taken (fewer than asked when the time budget ran out).
    pub steps: usize,
}

/// A trained network with the input and target standardisations it was trained with.
#[derive(Debug)]
pub struct Trained {
    /// The network (on the CPU, without autodiff).
    pub model: ResidualMlp,
    /// Input standardisation.
    pub inputs: Standardiser,
    /// Target standardisation (the identity for BCE).
    pub targets: Standardiser,
    /// What training measured.
    pub report: TrainReport,
}

/// A small seeded generator (SplitMix64) for the minibatch draw; the order needs no quality
/// beyond being reproducible.
pub(crate) struct SplitMix(pub(crate) u64);

impl SplitMix {
    pub(crate) fn next(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }
}

/// The loss of a batch.
///
/// # Shapes
/// `output` and `target`: `[batch, width]`; returns `[1]`.
pub fn loss(kind: Loss, output: Tensor<2>, target: Tensor<2>) -> Tensor<1> {
    match kind {
        // Numerically stable BCE on logits z: max(z, 0) - y z + log(1 + exp(-|z|)).
        Loss::BinaryCrossEntropy => {
            let z = output;
            (z.clone().clamp_min(0.0) - target * z.clone() + z.abs().neg().exp().log1p()).mean()
        }
        Loss::L1 => (output - target).abs().mean(),
    }
}

/// Where a training run is, for a progress bar.
#[derive(Clone, Copy, Debug)]
pub struct Progress {
    /// Steps done.
    pub step: usize,
    /// Share of the run done, in [0, 1] (by steps or by the time budget, whichever is
    /// further).
    pub done: f64,
    /// Mean training loss of the last logged steps.
    pub loss: f32,
}

/// Trains a [`ResidualMlp`] on `train` on the autodiff `device`
/// ([`TrainDevice::autodiff_device`]), calling `progress` every `log_every` steps.
///
/// # Panics
/// If `train` is empty.
pub fn train(
    train: &Examples,
    kind: Loss,
    config: &TrainingConfig,
    device: &Device,
    progress: &mut dyn FnMut(Progress),
) -> Trained {
    assert!(!train.is_empty(), "no training examples");
    let cpu = Device::flex();
    cpu.seed(config.seed);
    let inputs = Standardiser::fit(&train.inputs, train.input_width);
    let targets = match kind {
        Loss::BinaryCrossEntropy => {
            Standardiser { mean: vec![0.0; train.target_width], std: vec![1.0; train.target_width] }
        }
        Loss::L1 => Standardiser::fit(&train.targets, train.target_width),
    };
    let mut x_all = train.inputs.clone();
    inputs.apply(&mut x_all);
    let mut y_all = train.targets.clone();
    targets.apply(&mut y_all);
    let data =
        Examples { inputs: x_all, targets: y_all, input_width: train.input_width, target_width: train.target_width };

    let mlp = ResidualMlpConfig::new(train.input_width, train.target_width)
        .with_hidden(config.hidden)
        .with_blocks(config.blocks);
    let mut model = onto_device(mlp.init(&cpu.clone().autodiff()), device);
    let mut optimizer = AdamConfig::new().init();
    let mut rng = SplitMix(config.seed ^ 0x5EED);
    let mut report = TrainReport { parameters: model.num_params(), ..Default::default() };
    let (mut acc, mut acc_n) = (0.0f32, 0usize);
    let start = Instant::now();
    let mut steps_done = 0;
    for step in 1..=config.steps {
        let budget = if config.max_seconds > 0.0 { start.elapsed().as_secs_f64() / config.max_seconds } else { 0.0 };
        let done = ((step - 1) as f64 / config.steps as f64).max(budget);
        if done >= 1.0 {
            break;
        }
        let learning_rate = config.learning_rate * (config.final_learning_rate / config.learning_rate).powf(done);
        let indices: Vec<usize> =
            (0..config.batch_size.min(data.len())).map(|_| (rng.next() % data.len() as u64) as usize).collect();
        let (x, y) = data.gather(&indices);
        let x = matrix(x, data.input_width, device); // [batch, input]
        let y = matrix(y, data.target_width, device); // [batch, output]
        let l = loss(kind, model.forward(x), y); // [1]
        acc += values(l.clone().detach())[0];
        acc_n += 1;
        let grads = GradientsParams::from_grads(l.backward(), &model);
        model = optimizer.step(learning_rate, model, grads);
        steps_done = step;
        if step % config.log_every.max(1) == 0 || step == config.steps {
            let loss = acc / acc_n as f32;
            report.losses.push((step, loss));
            progress(Progress { step, done, loss });
            (acc, acc_n) = (0.0, 0);
        }
    }
    report.seconds = start.elapsed().as_secs_f32();
    report.steps = steps_done;
    report.step_ms = 1000.0 * report.seconds / steps_done.max(1) as f32;
    Trained { model: model.valid().to_device(&cpu), inputs, targets, report }
}

/// Trains F_MR, the marker-reliability network both solvers register with, on its examples
/// ([`crate::data::reliability_examples`]): binary cross-entropy, the run's size from
/// `config`, on the autodiff `device`.
///
/// # Panics
/// If `examples` is empty.
pub fn train_reliability(
    examples: &Examples,
    config: &TrainingConfig,
    device: &Device,
    progress: &mut dyn FnMut(Progress),
) -> (ReliabilityNet, TrainReport) {
    let trained = train(examples, Loss::BinaryCrossEntropy, config, device, progress);
    let report = trained.report.clone();
    (ReliabilityNet(Network::new(trained, config.hidden, config.blocks)), report)
}
