/*!
Synthetic training data for the solver, made from real motions: the `body24` template
rig and the retargeting of source skeletons onto it ([`rig`], [`retarget`]), marker sets
skinned to the rig by linear blend skinning ([`markerset`]), per-subject body and suit
variation, the corruption real optical data suffers ([`corruption`], with gap lengths
measured from real takes in [`gaps`]), compact training shards ([`shard`]), and the
generator that makes whole data sets of them from motions ([`generate`]), and, with the
`dataset` feature, the builder that does so from a folder of motion files (`dataset`).

Without that feature it depends on `mocap-core` only, so the solver can read shards without
pulling in file formats; the `dataset` module reads motion files with `mocap-formats`. Conventions are the core's: metres, Z up, seconds.
*/
#![deny(missing_docs)]

pub mod corruption;
#[cfg(feature = "dataset")]
pub mod dataset;
pub mod gaps;
pub mod generate;
pub mod markerset;
pub mod retarget;
pub mod rig;
pub mod shard;
