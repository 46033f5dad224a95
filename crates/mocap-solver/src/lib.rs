/*!
The MoCap-Solver method (Chen et al. 2021) and what it is measured against: the robust
normalisation of raw markers (outlier detection and replacement, rigid registration guided
by the marker-reliability network F_MR), the Holden 2018 per-frame baseline, and the
evaluation harness with the metrics of the paper and its released code. MoCap-Solver's own
networks (the three autoencoders and the solver) are to come, behind the same
[`eval::Solver`] trait.

It depends on `mocap-core`, and on `mocap-synth` for its training shards and the
evaluation's corruption, never on file formats. Conventions are the core's: metres, Z up,
seconds. The networks run on burn 0.22's pure-Rust CPU backend (`Device::flex()`).

Normalisation: [`outliers`] (one window), [`registration`] (one window), [`normalise`] (a
whole take, window by window). The networks follow burn's example layout: [`model`] (the
residual MLP both share), [`data`] (examples cut from shards), [`training`] (the loop) and
[`inference`] (running and saving networks). [`baseline`] puts the Holden baseline together
(train, save, load, solve a take or a labelled capture), [`smoothing`] is its optional
Savitzky-Golay filter, [`eval`] the harness and [`metrics`] the numbers.
*/
#![deny(missing_docs)]

pub mod baseline;
pub mod capture;
pub mod data;
pub mod encoders;
pub mod eval;
pub mod inference;
pub mod kinematics;
pub mod metrics;
pub mod model;
pub mod normalise;
pub mod outliers;
pub mod registration;
pub mod skeletal;
pub mod smoothing;
pub mod solver;
pub mod training;
