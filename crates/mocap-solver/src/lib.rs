/*!
The MoCap-Solver method (Chen et al. 2021) and what it is measured against: the robust
normalisation of raw markers (outlier detection and replacement, rigid registration),
the metrics of the paper and its released code, and — to come — the neural solver and
the Holden 2018 baseline.

It depends on `mocap-core` only, never on file formats. Conventions are the core's:
metres, Z up, seconds.
*/
#![deny(missing_docs)]

pub mod metrics;
pub mod outliers;
pub mod registration;
