/*!
The MoCap-Solver method (Chen et al. 2021) and what it is measured against: the robust
normalisation of raw markers (outlier detection and replacement, rigid registration guided
by the marker-reliability network F_MR), the three MoCap-Encoders and the solver that
predicts their codes, the Holden 2018 per-frame baseline, the one call that solves a
labelled capture with either ([`capture::Model::solve_capture`], used by the CLI, the C ABI
and the Blender add-on alike), and the evaluation harness with the metrics of the paper and
its released code.

It depends on `mocap-core`, and on `mocap-synth` for its training shards, the marker set and
the evaluation's corruption, never on file formats. Conventions are the core's: metres, Z up,
seconds. The networks run on burn 0.22's pure-Rust CPU backend (`Device::flex()`); training
can run on burn's wgpu or CUDA backend instead ([`training::TrainDevice`], with the crate's
`wgpu` or `cuda` feature), and the trained networks come back to the CPU to be saved and to
solve.

Normalisation: [`outliers`] (one window), [`registration`] (one window), [`normalise`] (a
whole take, window by window). MoCap-Solver: [`skeletal`] (skeleton-aware operators),
[`kinematics`] (FK and LBS on tensors), [`encoders`] (the networks), [`solver`] (training
and solving), [`refine`] (the per-frame marker fit after it) with its [`pose_prior`]. The baseline
follows burn's example layout: [`model`] (the residual MLP it shares with F_MR), [`data`]
(examples cut from shards), [`training`] (the loop) and [`inference`] (running and saving
networks); [`baseline`] puts it together and [`smoothing`] is its optional Savitzky-Golay
filter. Both solvers implement [`interface::Solver`]: [`capture`] (the front ends' call)
and [`eval`] (the harness, with [`metrics`] the numbers) go through it. [`io`] reads and
writes every file: model folders, networks, checkpoints and shards.
*/
#![deny(missing_docs)]

pub mod baseline;
pub mod capture;
pub mod data;
pub mod encoders;
pub mod eval;
pub mod inference;
pub mod interface;
pub mod io;
pub mod kinematics;
pub mod metrics;
pub mod model;
mod normal_equations;
pub mod normalise;
pub mod outliers;
pub mod pose_prior;
pub mod refine;
pub mod registration;
pub mod relabel;
pub mod skeletal;
pub mod smoothing;
pub mod solver;
pub mod suit;
pub mod training;
