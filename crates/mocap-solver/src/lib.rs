/*!
The MoCap-Solver method (Chen et al. 2021) and what it is measured against: the robust
normalisation of raw markers (outlier detection and replacement, rigid registration),
the marker-reliability network F_MR, the Holden 2018 baseline, and the metrics of the paper
and its released code. The neural solver itself is to come.

It depends on `mocap-core`, and on `mocap-synth` for its training shards, never on file
formats. Conventions are the core's: metres, Z up, seconds. The networks run on burn 0.22's
pure-Rust CPU backend (`Device::flex()`).

The networks follow burn's example layout: [`model`] (the residual MLP both share),
[`data`] (examples cut from shards), [`training`] (the loop) and [`inference`] (F_MR as a
[`registration::ReliabilityModel`], the baseline's post-processing).
*/
#![deny(missing_docs)]

pub mod baseline;
pub mod data;
pub mod eval;
pub mod inference;
pub mod metrics;
pub mod model;
pub mod normalise;
pub mod outliers;
pub mod registration;
pub mod smoothing;
pub mod training;
