/*!
Synthetic training data for the solver, made from real motions: the `body24` template
rig and the retargeting of source skeletons onto it ([`rig`], [`retarget`]), marker sets
skinned to the rig by linear blend skinning ([`markerset`]), per-subject body and suit
variation, the corruption real optical data suffers ([`corruption`], with gap lengths
measured from real takes in [`gaps`]), compact training shards ([`shard`]), the generator
that makes whole data sets of them from motions ([`generate`]), and a data set's shards and
manifest in memory ([`dataset`]).

It depends on `mocap-core` only: it works on motions and bytes in memory, and reading motion
files and writing data-set folders is the caller's (`mocap synth`). Conventions are the
core's: metres, Z up, seconds.
*/
#![deny(missing_docs)]

pub mod corruption;
pub mod dataset;
pub mod gaps;
pub mod generate;
pub mod markerset;
pub mod retarget;
pub mod rig;
pub mod shard;
