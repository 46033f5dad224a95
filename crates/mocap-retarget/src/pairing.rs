//! Which target joint follows which source joint, and the bones whose directions the
//! transfer keeps.

use crate::anatomy::Anatomy;
use glam::Vec3;

/// Bones shorter than this (metres) are not aimed: see [`Pairing::new`].
pub const SHORTEST_BONE: f32 = 1e-3;

/// A bone the transfer aims: from a joint to the next joint both skeletons have along a
/// chain, in both skeletons.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Bone {
    /// Target joint the bone starts at, and the one it ends at.
    pub target: (usize, usize),
    /// The same bone's joints in the source.
    pub source: (usize, usize),
}

/// Target joints paired with source joints.
#[derive(Clone, Debug, PartialEq)]
pub struct Pairing {
    /// Per target joint, the source joint whose motion it takes (`None`: it keeps its
    /// rest pose relative to its parent).
    pub source_of: Vec<Option<usize>>,
    /// Per target joint, the part it was found to be (`None` when unmapped).
    pub part: Vec<Option<String>>,
    /// The bones aimed, chain by chain, each from its root down.
    pub bones: Vec<Bone>,
    /// Target and source pelvis.
    pub pelvis: (usize, usize),
    /// Target and source chest.
    pub chest: (usize, usize),
    /// Per leg (left, right): target thigh, shin and foot joints, and the source's.
    pub legs: [([usize; 3], [usize; 3]); 2],
    /// Per side (left, right): target and source upper arm.
    pub upper_arms: [(usize, usize); 2],
}

/// Pairs the joints of two chains of different lengths by their place along the chain,
/// each joint used once: the ends with the ends, the joints of the longer chain nearest
/// the shorter chain's joints with them.
fn pair_chain(target: &[usize], source: &[usize]) -> Vec<(usize, usize)> {
    let (nt, ns) = (target.len(), source.len());
    if nt == 0 || ns == 0 {
        return Vec::new();
    }
    let at = |k: usize, of: usize, onto: usize| {
        if of == 1 { 0 } else { ((k as f64 * (onto - 1) as f64 / (of - 1) as f64).round()) as usize }
    };
    if nt >= ns {
        (0..ns).map(|k| (target[at(k, ns, nt)], source[k])).collect()
    } else {
        (0..nt).map(|k| (target[k], source[at(k, nt, ns)])).collect()
    }
}

impl Pairing {
    /// Pairs `target`'s parts with `source`'s (`*_rest`: the skeletons' rest positions).
    /// A joint at the same place as the paired joint before it on its chain (nearer than
    /// [`SHORTEST_BONE`] in either skeleton) is left unpaired, to move with its parent:
    /// converted skeletons often hold such joints (CMU's `LowerBack` on `Hips`), and the
    /// bone between them has no direction to carry.
    pub fn new(target: &Anatomy, source: &Anatomy, target_rest: &[Vec3], source_rest: &[Vec3]) -> Pairing {
        let joints = target_rest.len();
        let mut source_of = vec![None; joints];
        let mut part = vec![None; joints];
        for (j, name) in target.parts() {
            part[j] = Some(name);
        }
        let mut bones = Vec::new();
        // Pairs a chain's joints, and adds the bones between consecutive pairs.
        let mut chain = |pairs: Vec<(usize, usize)>, source_of: &mut Vec<Option<usize>>| {
            let mut kept: Vec<(usize, usize)> = Vec::with_capacity(pairs.len());
            for (t, s) in pairs {
                let apart = kept.last().is_none_or(|&(pt, ps)| {
                    target_rest[t].distance(target_rest[pt]) >= SHORTEST_BONE
                        && source_rest[s].distance(source_rest[ps]) >= SHORTEST_BONE
                });
                if apart {
                    kept.push((t, s));
                }
            }
            for &(t, s) in &kept {
                source_of[t] = Some(s);
            }
            for w in kept.windows(2) {
                bones.push(Bone { target: (w[0].0, w[1].0), source: (w[0].1, w[1].1) });
            }
        };
        let trunk = |a: &Anatomy| -> (Vec<usize>, Vec<usize>) { (a.spine.clone(), a.neck.clone()) };
        let ((t_spine, t_neck), (s_spine, s_neck)) = (trunk(target), trunk(source));
        let mut pairs = vec![(target.pelvis, source.pelvis)];
        pairs.extend(pair_chain(&t_spine, &s_spine));
        pairs.push((target.chest, source.chest));
        pairs.extend(pair_chain(&t_neck, &s_neck));
        pairs.push((target.head, source.head));
        chain(pairs, &mut source_of);
        for side in 0..2 {
            let (tl, sl) = (&target.legs[side], &source.legs[side]);
            let mut pairs = vec![(tl.thigh, sl.thigh), (tl.shin, sl.shin), (tl.foot, sl.foot)];
            if let (Some(t), Some(s)) = (tl.toe, sl.toe) {
                pairs.push((t, s));
            }
            chain(pairs, &mut source_of);
            let (ta, sa) = (&target.arms[side], &source.arms[side]);
            let mut pairs = pair_chain(&ta.collar, &sa.collar);
            pairs.extend([(ta.upper, sa.upper), (ta.fore, sa.fore), (ta.hand, sa.hand)]);
            if let (Some(t), Some(s)) = (ta.hand_end, sa.hand_end) {
                pairs.push((t, s));
            }
            chain(pairs, &mut source_of);
        }
        // Parts of the target with nothing to follow in the source stay unmapped.
        for (j, p) in part.iter_mut().enumerate() {
            if source_of[j].is_none() {
                *p = None;
            }
        }
        let leg = |side: usize| {
            let (t, s) = (&target.legs[side], &source.legs[side]);
            ([t.thigh, t.shin, t.foot], [s.thigh, s.shin, s.foot])
        };
        Pairing {
            source_of,
            part,
            bones,
            pelvis: (target.pelvis, source.pelvis),
            chest: (target.chest, source.chest),
            legs: [leg(0), leg(1)],
            upper_arms: [0, 1].map(|s| (target.arms[s].upper, source.arms[s].upper)),
        }
    }

    /// The bone starting at target joint `j`, if one does.
    pub fn bone_from(&self, j: usize) -> Option<&Bone> {
        self.bones.iter().find(|b| b.target.0 == j)
    }
}

#[cfg(test)]
mod tests {
    use super::pair_chain;

    #[test]
    fn chains_pair_ends_with_ends_and_each_joint_once() {
        assert_eq!(pair_chain(&[10, 11, 12, 13, 14], &[0, 1, 2]), vec![(10, 0), (12, 1), (14, 2)]);
        assert_eq!(pair_chain(&[10, 11], &[0, 1, 2]), vec![(10, 0), (11, 2)]);
        assert_eq!(pair_chain(&[10], &[0, 1]), vec![(10, 0)]);
        assert!(pair_chain(&[], &[0]).is_empty());
    }
}
