/*!
MoCap-Solver as a whole (paper section 3): training the three encoders and the solver on
synthetic takes, saving and loading the model, and solving raw markers.

# Windows
A take is cut into windows of `window` frames twice, starting at frame 0 and at frame
`window / 2`, so windows start every half window and overlap by half (the paper's 64 frames
with 32 of overlap). Outliers are handled once, in the first pass's windows (O2 outlier
replacement, [`crate::outliers`]), and both passes cut their windows from that cleaned take
and register them (R2 with F_MR, [`crate::normalise`]), in training as at run time, so the
solver sees at run time what it saw in training. The networks work in each window's
registered frame.

# Per-window targets
- motion: per frame, every joint's local rotation (the root's: its rotation in the window
  frame) as a quaternion `(x, y, z, w)` made sign-continuous, then the root's position:
  `4 J + 3` channels;
- skeleton: each joint's rest offset from its parent, `3 J`;
- configuration: each marker's offset in each of its `slots` skinning joints, `3 M slots`;
- the clean markers and the joint positions of the window, for the marker and joint losses.

# Solving a take
Windows are registered, encoded, decoded and blended a chunk at a time, so an hour-long take
holds no window intermediates beyond a chunk's and every window's codes. With per-take
aggregation (on by default, beyond the paper)
the skeleton and configuration codes of all windows are reduced to their per-dimension
median and decoded once, so bone lengths are constant over the take, and every window's
motion is decoded against that skeleton. Windows are mapped back to global coordinates and
blended where they overlap with triangular weights (rotations by normalised weighted sum).
Last, beyond the paper, the take's skeleton and configuration are calibrated on a sample of
its frames and every frame's pose fitted to the captured markers ([`crate::refine`], as the
card's `refinement` says).

# A model folder
`model.json` (the [`SolverCard`]), `networks.bpk` (the four networks, f16),
`reliability.bpk` + `reliability.json` (F_MR).

# Layout
`windows` cuts and normalises the training windows, `recipe` says how to train, `card` is
what a model is (its card, shapes and networks), `decoder` decodes codes into poses and
holds the losses, `training` trains F_MR and the four networks and `solve` solves takes
(the [`crate::interface::Solver`] impl included); model folders are read and written by
[`crate::io`].
*/

mod card;
mod decoder;
mod recipe;
mod solve;
mod training;
mod windows;

pub use card::{KIND, MocapSolverModel, Networks, PART_WEIGHTS, SolverCard, Standardisers};
pub use recipe::{SolverStage, SolverTraining, SolverTrainingReport, StageReport, TRAINING_WINDOW};
pub use solve::{SolvedFrames, SolvedPoses};
pub use training::{train_mocap_solver, train_mocap_solver_with};
pub use windows::{Windows, skin_layout};
