//! Times the pieces of one MoCap-Solver training step on random inputs, forward and backward:
//! the solver's MLP, the decoders, forward kinematics and skinning, at the paper's sizes
//! (24 joints, 41 markers of two slots, 64-frame windows, 64 windows a batch).
//!
//! `cargo run --release -p mocap-solver --example profile`

use burn::prelude::*;
use mocap_solver::encoders::{ConfigAe, Hierarchy, MotionAe, NetworkSizes, SkeletonAe, SolverNet, SolverWidths};
use mocap_solver::kinematics::{SkinLayout, forward_kinematics};
use std::time::Instant;

fn main() {
    let device = Device::flex().autodiff();
    let parents: Vec<Option<usize>> = mocap_synth::rig::Rig::body24().joints().iter().map(|j| j.parent).collect();
    let (joints, markers, slots, window) = (parents.len(), 41, 2, 64);
    let hierarchy = Hierarchy::new(&parents);
    let sizes = NetworkSizes::new();
    let widths = SolverWidths {
        input: window * markers * 4,
        skeleton: SkeletonAe::latent(&hierarchy, &sizes),
        config: sizes.config_latent,
        motion: MotionAe::latent(&hierarchy, &sizes, window),
    };
    let skeleton = SkeletonAe::new(&hierarchy, &sizes, &device);
    let config = ConfigAe::new(3 * markers * slots, 3 * joints, &sizes, &device);
    let motion = MotionAe::new(&hierarchy, &sizes, 3 * joints, &device);
    let solver = SolverNet::new(widths, &sizes, &device);
    let n = 64;
    let t = Instant::now();
    let x = Tensor::<2>::random([n, widths.input], burn::tensor::Distribution::Normal(0.0, 1.0), &device);
    let (zs, zc, zm) = solver.forward(x);
    let l = zs.clone().mean() + zc.clone().mean() + zm.clone().mean();
    let _ = l.backward();
    println!("solver mlp fwd+bwd {:?}", t.elapsed());
    let t = Instant::now();
    let (zs, zc, zm) =
        solver.forward(Tensor::random([n, widths.input], burn::tensor::Distribution::Normal(0.0, 1.0), &device));
    let skel = skeleton.decode(zs);
    let decoded = motion.decode(zm, skel.clone(), 64);
    let l = decoded.mean() + config.decode(zc, skel).mean();
    let _ = l.backward();
    println!("+ decoders fwd+bwd {:?}", t.elapsed());
    let t = Instant::now();
    let local =
        Tensor::<3>::random([n * 64, 24, 4], burn::tensor::Distribution::Normal(0.0, 1.0), &device).require_grad();
    let root = Tensor::<2>::zeros([n * 64, 3], &device);
    let off = Tensor::<3>::random([n * 64, 24, 3], burn::tensor::Distribution::Normal(0.0, 0.1), &device);
    let (rot, pos) = forward_kinematics(local.clone(), root.clone(), off.clone(), &parents);
    let l = pos.clone().mean() + rot.clone().mean();
    let _ = l.backward();
    println!("fk fwd+bwd {:?}", t.elapsed());
    let (rot, pos) = forward_kinematics(local, root, off, &parents);
    let t = Instant::now();
    let skin = SkinLayout { slots: 2, joints: (0..82).map(|k| k % 24).collect(), weights: vec![0.5; 82] };
    let c =
        Tensor::<4>::random([n * 64, 41, 2, 3], burn::tensor::Distribution::Normal(0.0, 0.1), &device).require_grad();
    let m = skin.skin(rot, pos, c);
    let _ = m.mean().backward();
    println!("lbs fwd+bwd {:?}", t.elapsed());
}
