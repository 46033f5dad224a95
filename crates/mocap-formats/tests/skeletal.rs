//! BVH and ASF/AMC against the shared test files: every file reads, counts match
//! SOURCES.md, forward kinematics matches independent reference implementations written
//! here with plain matrices, BVH write -> read keeps every world position, and no prefix
//! or mutation of a file makes a reader panic.

use mocap_core::{LengthUnit, Motion, Skeleton, Vec3};
use mocap_formats::{ReadOptions, SkeletalFile, WriteOptions, amc, bvh};
use mocap_testdata::{files, name, shared};
use std::collections::HashMap;
use std::path::{Path, PathBuf};

/// The ASF/AMC pairs of the test data.
fn acclaim_pairs(dir: &Path) -> Vec<(PathBuf, PathBuf)> {
    vec![
        (dir.join("cmu_11.asf"), dir.join("cmu_11_01.amc")),
        (dir.join("hdm05_HDM_dg.asf"), dir.join("hdm05_HDM_dg_06-03_03_120.amc")),
    ]
}

fn read_pair(asf: &Path, amc: &Path) -> SkeletalFile {
    amc::read_amc(&std::fs::read(asf).unwrap(), &std::fs::read(amc).unwrap(), &ReadOptions::default()).unwrap()
}

/// World positions of every joint and then every end site, by name.
fn world(skeleton: &Skeleton, motion: &Motion, frame: usize) -> HashMap<String, Vec3> {
    let w = motion.world_transforms(skeleton, frame);
    let mut out = HashMap::new();
    for (j, (r, p)) in skeleton.joints.iter().zip(&w) {
        out.insert(j.name.clone(), *p);
        if let Some(e) = j.end_site {
            out.insert(format!("{} end", j.name), *p + *r * e);
        }
    }
    out
}

#[test]
fn every_test_file_reads_with_the_documented_counts() {
    let Some(dir) = shared("testdata") else {
        return;
    };
    // file: (joints, end sites, frames, frame rate) from SOURCES.md.
    let expected: HashMap<&str, (usize, usize, usize, f64)> = [
        ("bandai1_walk_normal_002.bvh", (22, 5, 31, 30.0)),
        ("bandai2_wave-left-hand_active_011.bvh", (22, 5, 19, 30.0)),
        ("bvhpython_test_freebvh.bvh", (55, 15, 69, 30.0)),
        ("cmu_131_03_cmuconvert-max.bvh", (31, 7, 1102, 120.0)),
        // SOURCES.md gives the reciprocal of the rounded Frame Time (120.005); the reader
        // reads the rate that time was rounded from.
        ("dme_xia_angry_13_000.bvh", (31, 7, 140, 120.0)),
        ("fairmotion_pfnn_hierarchy.bvh", (31, 7, 60, 30.0)),
        ("fairmotion_sinusoidal.bvh", (4, 0, 120, 60.0)),
        ("lafan1resolved_Geno_bind.bvh", (75, 21, 2, 60.0)),
        ("pymo_AV_8Walk_Meredith_HVHA_Rep1.bvh", (23, 7, 1064, 120.0)),
    ]
    .into_iter()
    .collect();
    let bvhs = files(&dir.join("bvh"), ".bvh");
    assert_eq!(bvhs.len(), expected.len(), "{bvhs:?}");
    for path in &bvhs {
        let f = bvh::read_bytes(&std::fs::read(path).unwrap(), &ReadOptions::default())
            .unwrap_or_else(|e| panic!("{}: {e}", name(path)));
        let (joints, ends, frames, rate) = expected[name(path).as_str()];
        let s = &f.skeleton;
        s.validate().unwrap();
        assert_eq!(s.len(), joints, "{}", name(path));
        assert_eq!(s.joints.iter().filter(|j| j.end_site.is_some()).count(), ends, "{}", name(path));
        assert_eq!(f.motion.frame_count(), frames, "{}", name(path));
        assert!((f.motion.frame_rate - rate).abs() < 1e-3, "{}: {}", name(path), f.motion.frame_rate);
        assert!(f.warnings.iter().any(|w| w.message.contains("declares no unit")), "{}", name(path));
        if name(path).starts_with("bandai") {
            // Six channels on every joint: the position channels drive the translations.
            let moved = (1..joints).any(|j| (f.motion.translations[j] - s.joints[j].offset).length() > 1e-4);
            assert!(moved, "{}", name(path));
        }
    }
    assert_eq!(
        bvh::read_bytes(&std::fs::read(dir.join("bvh/bvhpython_test_freebvh.bvh")).unwrap(), &ReadOptions::default())
            .unwrap()
            .skeleton
            .joints[0]
            .name,
        "mixamorig:Hips"
    );

    for ((asf, amc), frames) in acclaim_pairs(&dir.join("asf_amc")).into_iter().zip([597, 202]) {
        let f = read_pair(&asf, &amc);
        f.skeleton.validate().unwrap();
        assert_eq!(f.skeleton.len(), 31, "{}", name(&asf));
        assert_eq!(f.motion.frame_count(), frames, "{}", name(&amc));
        let alone = amc::read_asf(&std::fs::read(&asf).unwrap(), &ReadOptions::default()).unwrap();
        assert_eq!(alone.skeleton, f.skeleton);
        assert_eq!(alone.motion.frame_count(), 1);
    }
}

/// A 4×4 homogeneous transform, row-major, f64: the reference implementations below
/// share nothing with the readers.
type M4 = [[f64; 4]; 4];

fn mul(a: &M4, b: &M4) -> M4 {
    let mut m = [[0.0; 4]; 4];
    for (i, row) in m.iter_mut().enumerate() {
        for (j, v) in row.iter_mut().enumerate() {
            *v = (0..4).map(|k| a[i][k] * b[k][j]).sum();
        }
    }
    m
}

fn translate(t: [f64; 3]) -> M4 {
    [[1.0, 0.0, 0.0, t[0]], [0.0, 1.0, 0.0, t[1]], [0.0, 0.0, 1.0, t[2]], [0.0, 0.0, 0.0, 1.0]]
}

/// Rotation by `deg` degrees about axis 0 (X), 1 (Y) or 2 (Z).
fn rotate(axis: usize, deg: f64) -> M4 {
    let (s, c) = deg.to_radians().sin_cos();
    let (i, j) = [(1, 2), (2, 0), (0, 1)][axis];
    let mut m = translate([0.0; 3]);
    m[i][i] = c;
    m[j][j] = c;
    m[i][j] = -s;
    m[j][i] = s;
    m
}

fn transpose_rotation(a: &M4) -> M4 {
    let mut m = translate([0.0; 3]);
    for (i, row) in m.iter_mut().enumerate().take(3) {
        for (j, v) in row.iter_mut().enumerate().take(3) {
            *v = a[j][i];
        }
    }
    m
}

fn apply(m: &M4, p: [f64; 3]) -> [f64; 3] {
    [0, 1, 2].map(|i| m[i][0] * p[0] + m[i][1] * p[1] + m[i][2] * p[2] + m[i][3])
}

/// A point of a Y-up file, in file units, in our frame: (x, y, z) -> (x, -z, y) · unit.
fn y_up_to_ours(p: [f64; 3], unit: f64) -> Vec3 {
    Vec3::new((p[0] * unit) as f32, (-p[2] * unit) as f32, (p[1] * unit) as f32)
}

fn assert_close(got: Vec3, want: Vec3, what: &str) {
    assert!((got - want).length() < 1e-5, "{what}: got {got}, want {want} ({} m off)", (got - want).length());
}

/// World positions (file units) of every joint and end site in every frame, from a
/// word-by-word BVH parse and 4×4 matrices: local = T(offset, with position channels
/// replacing components) · R(first channel) · R(second) · R(third).
fn reference_bvh_fk(text: &str) -> Vec<Vec<[f64; 3]>> {
    let w: Vec<&str> = text.split_whitespace().collect();
    let (mut parents, mut offsets, mut channels, mut ends) = (vec![], vec![], vec![], vec![]);
    let mut stack: Vec<(usize, bool)> = vec![]; // (joint, is an end site)
    let mut i = 1;
    while w[i] != "MOTION" {
        match w[i] {
            "ROOT" | "JOINT" => {
                parents.push(stack.last().map(|&(j, _)| j));
                stack.push((offsets.len(), false));
                offsets.push([0.0; 3]);
                channels.push(vec![]);
                ends.push(None);
                i += 2;
            }
            "End" => {
                stack.push((stack.last().unwrap().0, true));
                i += 2;
            }
            "OFFSET" => {
                let v = [w[i + 1], w[i + 2], w[i + 3]].map(|s| s.parse::<f64>().unwrap());
                let &(j, end) = stack.last().unwrap();
                if end {
                    ends[j] = Some(v);
                } else {
                    offsets[j] = v;
                }
                i += 4;
            }
            "CHANNELS" => {
                let n: usize = w[i + 1].parse().unwrap();
                channels[stack.last().unwrap().0] = w[i + 2..i + 2 + n].to_vec();
                i += 2 + n;
            }
            "}" => {
                stack.pop();
                i += 1;
            }
            _ => i += 1,
        }
    }
    let start = w.iter().position(|&s| s == "Time:").unwrap() + 2;
    let values: Vec<f64> = w[start..].iter().map(|s| s.parse().unwrap()).collect();
    let per_frame: usize = channels.iter().map(Vec::len).sum();
    values
        .chunks_exact(per_frame)
        .map(|row| {
            let mut k = 0;
            let mut global: Vec<M4> = vec![];
            let mut out = vec![];
            for j in 0..offsets.len() {
                let mut t = offsets[j];
                let mut r = translate([0.0; 3]);
                for c in &channels[j] {
                    let axis = (c.as_bytes()[0] - b'X') as usize;
                    if c.ends_with("position") {
                        t[axis] = row[k];
                    } else {
                        r = mul(&r, &rotate(axis, row[k]));
                    }
                    k += 1;
                }
                let local = mul(&translate(t), &r);
                let g = match parents[j] {
                    Some(p) => mul(&global[p], &local),
                    None => local,
                };
                out.push(apply(&g, [0.0; 3]));
                if let Some(e) = ends[j] {
                    out.push(apply(&g, e));
                }
                global.push(g);
            }
            out
        })
        .collect()
}

#[test]
fn bvh_forward_kinematics_matches_a_reference_in_the_file_frame() {
    let Some(dir) = shared("testdata/bvh") else {
        return;
    };
    for path in files(&dir, ".bvh") {
        let bytes = std::fs::read(&path).unwrap();
        let f = bvh::read_bytes(&bytes, &ReadOptions::default()).unwrap();
        let unit = f.source.unit.metres();
        let reference = reference_bvh_fk(&String::from_utf8_lossy(&bytes));
        assert_eq!(reference.len(), f.motion.frame_count(), "{}", name(&path));
        for (frame, want) in reference.iter().enumerate() {
            let w = f.motion.world_transforms(&f.skeleton, frame);
            let got = f
                .skeleton
                .joints
                .iter()
                .zip(&w)
                .flat_map(|(j, (r, p))| std::iter::once(*p).chain(j.end_site.map(|e| *p + *r * e)));
            let mut n = 0;
            for (g, want) in got.zip(want) {
                assert_close(g, y_up_to_ours(*want, unit), &format!("{} frame {frame} point {n}", name(&path)));
                n += 1;
            }
            assert_eq!(n, want.len());
        }
    }
}

#[test]
fn bvh_write_then_read_keeps_every_world_position() {
    let Some(dir) = shared("testdata") else {
        return;
    };
    let mut cases: Vec<(String, SkeletalFile)> = files(&dir.join("bvh"), ".bvh")
        .into_iter()
        .map(|p| (name(&p), bvh::read_bytes(&std::fs::read(&p).unwrap(), &ReadOptions::default()).unwrap()))
        .collect();
    for (asf, amc) in acclaim_pairs(&dir.join("asf_amc")) {
        cases.push((name(&amc), read_pair(&asf, &amc)));
    }
    for (file, f) in &cases {
        for options in
            [WriteOptions::default(), WriteOptions { unit: Some(LengthUnit::Millimetre), ..Default::default() }]
        {
            let mut out = Vec::new();
            bvh::write(&f.skeleton, &f.motion, &mut out, &options).unwrap();
            let unit = options.unit.unwrap_or(LengthUnit::Centimetre);
            let back = bvh::read_bytes(&out, &ReadOptions { unit: Some(unit), ..Default::default() }).unwrap();
            assert!(back.warnings.is_empty(), "{file}: {:?}", back.warnings);
            assert_eq!(back.motion.frame_count(), f.motion.frame_count(), "{file}");
            assert!((back.motion.frame_rate / f.motion.frame_rate - 1.0).abs() < 1e-12, "{file}");
            assert_eq!(back.skeleton.len(), f.skeleton.len());
            for frame in 0..f.motion.frame_count() {
                let (a, b) = (world(&f.skeleton, &f.motion, frame), world(&back.skeleton, &back.motion, frame));
                assert_eq!(a.len(), b.len(), "{file}");
                for (k, p) in &a {
                    assert_close(b[k], *p, &format!("{file} ({unit}) frame {frame} {k}"));
                }
            }
        }
    }
}

/// An ASF read word by word, for the reference.
struct RefAsf {
    /// name -> (C, direction × length, dofs)
    bones: HashMap<String, (M4, [f64; 3], Vec<String>)>,
    children: HashMap<String, Vec<String>>,
}

fn reference_asf(text: &str) -> RefAsf {
    let mut bones = HashMap::new();
    let mut children: HashMap<String, Vec<String>> = HashMap::new();
    let mut section = "";
    let (mut name, mut dir, mut len, mut c, mut dofs) = (String::new(), [0.0; 3], 0.0, translate([0.0; 3]), vec![]);
    for line in text.lines() {
        let t: Vec<&str> = line.split_whitespace().collect();
        let Some(&key) = t.first() else { continue };
        let num = |i: usize| t[i].parse::<f64>().unwrap();
        if key.starts_with(':') {
            section = key;
            continue;
        }
        match (section, key) {
            (":root", "orientation") => assert_eq!([num(1), num(2), num(3)], [0.0; 3]),
            (":root", "order") => assert_eq!(t[1..], ["TX", "TY", "TZ", "RX", "RY", "RZ"]),
            (":bonedata", "name") => name = t[1].to_string(),
            (":bonedata", "direction") => dir = [num(1), num(2), num(3)],
            (":bonedata", "length") => len = num(1),
            (":bonedata", "axis") => {
                assert_eq!(t[4], "XYZ");
                c = mul(&rotate(2, num(3)), &mul(&rotate(1, num(2)), &rotate(0, num(1))));
            }
            (":bonedata", "dof") => dofs = t[1..].iter().map(|s| s.to_string()).collect(),
            (":bonedata", "end") => {
                bones.insert(std::mem::take(&mut name), (c, dir.map(|d| d * len), std::mem::take(&mut dofs)));
            }
            (":hierarchy", "begin" | "end") => {}
            (":hierarchy", parent) => {
                children.insert(parent.into(), t[1..].iter().map(|s| s.to_string()).collect());
            }
            _ => {}
        }
    }
    RefAsf { bones, children }
}

/// Acclaim forward kinematics in each bone's local frame, as CMU's viewer draws it:
/// F_child = F_parent · T(l·C_parent⁻¹·d of the parent) · C_parent⁻¹ · C_child · Rz·Ry·Rx,
/// F_root = T(root position) · Rz·Ry·Rx. Returns name -> (start, end) in file units.
fn reference_acclaim_fk(asf: &RefAsf, values: &HashMap<String, Vec<f64>>) -> HashMap<String, ([f64; 3], [f64; 3])> {
    let root = &values["root"];
    let m = |rx: f64, ry: f64, rz: f64| mul(&rotate(2, rz), &mul(&rotate(1, ry), &rotate(0, rx)));
    let f_root = mul(&translate([root[0], root[1], root[2]]), &m(root[3], root[4], root[5]));
    let mut out = HashMap::new();
    let identity = translate([0.0; 3]);
    // (bone, parent frame, parent C, parent bone vector in its local frame)
    let mut todo: Vec<(String, M4, M4, [f64; 3])> =
        asf.children["root"].iter().map(|c| (c.clone(), f_root, identity, [0.0; 3])).collect();
    while let Some((bone, f_parent, c_parent, v_parent)) = todo.pop() {
        let (c, vector, dofs) = &asf.bones[&bone];
        let mut angles = [0.0; 3];
        for (d, v) in dofs.iter().zip(values.get(&bone).map_or(&[][..], |v| v)) {
            angles[(d.as_bytes()[1] - b'x') as usize] = *v;
        }
        let c_parent_inv = transpose_rotation(&c_parent);
        let f = mul(
            &mul(&mul(&f_parent, &translate(v_parent)), &mul(&c_parent_inv, c)),
            &m(angles[0], angles[1], angles[2]),
        );
        let c_inv = transpose_rotation(c);
        let local_vector = apply(&c_inv, *vector);
        out.insert(bone.clone(), (apply(&f, [0.0; 3]), apply(&f, local_vector)));
        for child in asf.children.get(&bone).into_iter().flatten() {
            todo.push((child.clone(), f, *c, local_vector));
        }
    }
    out
}

#[test]
fn acclaim_forward_kinematics_matches_a_reference() {
    let Some(dir) = shared("testdata/asf_amc") else {
        return;
    };
    let unit = 0.0254 / 0.45;
    for (asf_path, amc_path) in acclaim_pairs(&dir) {
        let f = read_pair(&asf_path, &amc_path);
        let asf = reference_asf(&String::from_utf8_lossy(&std::fs::read(&asf_path).unwrap()));
        // Frames of the AMC as bone -> values.
        let amc_text = String::from_utf8_lossy(&std::fs::read(&amc_path).unwrap()).into_owned();
        let mut frames: Vec<HashMap<String, Vec<f64>>> = vec![];
        for line in amc_text.lines().filter(|l| !l.starts_with([':', '#'])) {
            let t: Vec<&str> = line.split_whitespace().collect();
            if t.len() == 1 && t[0].parse::<u32>().is_ok() {
                frames.push(HashMap::new());
            } else if !t.is_empty() {
                let v = t[1..].iter().map(|s| s.parse().unwrap()).collect();
                frames.last_mut().unwrap().insert(t[0].to_string(), v);
            }
        }
        assert_eq!(frames.len(), f.motion.frame_count());
        let picks: Vec<usize> = (0..frames.len()).step_by(37).chain([frames.len() - 1]).collect();
        for frame in picks {
            let want = reference_acclaim_fk(&asf, &frames[frame]);
            let w = f.motion.world_transforms(&f.skeleton, frame);
            assert_close(w[0].1, y_up_to_ours(frames[frame]["root"][..3].try_into().unwrap(), unit), "root");
            for (j, (r, p)) in f.skeleton.joints.iter().zip(&w).skip(1) {
                let (start, end) = want[&j.name];
                let what = format!("{} frame {frame} {}", name(&amc_path), j.name);
                assert_close(*p, y_up_to_ours(start, unit), &what);
                if let Some(e) = j.end_site {
                    assert_close(*p + *r * e, y_up_to_ours(end, unit), &format!("{what} end"));
                }
            }
            assert_eq!(want.len(), f.skeleton.len() - 1);
        }
    }
}

/// A small deterministic generator, so failures reproduce.
struct Rng(u64);
impl Rng {
    fn below(&mut self, n: usize) -> usize {
        self.0 ^= self.0 << 13;
        self.0 ^= self.0 >> 7;
        self.0 ^= self.0 << 17;
        (self.0 % n as u64) as usize
    }
}

/// Runs `read` on 64 prefixes and 100 single-byte mutations of `bytes`; returns the
/// descriptions of the inputs that panicked.
fn hostile_inputs(bytes: &[u8], seed: u64, read: &dyn Fn(&[u8])) -> Vec<String> {
    let mut panics = vec![];
    let mut run = |input: &[u8], what: String| {
        if std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| read(input))).is_err() {
            panics.push(what);
        }
    };
    for i in 0..64 {
        let len = bytes.len() * i / 63;
        run(&bytes[..len], format!("prefix {len}"));
    }
    let mut rng = Rng(seed | 1);
    let interesting = b"0123456789 \t\r\n{}-+.eE:#()abcXYZ\xff\x00";
    for _ in 0..100 {
        let mut m = bytes.to_vec();
        let at = rng.below(m.len().max(1));
        let b = if rng.below(2) == 0 { interesting[rng.below(interesting.len())] } else { rng.below(256) as u8 };
        match rng.below(3) {
            0 if !m.is_empty() => m[at] = b,
            1 => m.insert(at.min(m.len()), b),
            _ if !m.is_empty() => {
                m.remove(at);
            }
            _ => {}
        }
        run(&m, format!("mutation at {at} with byte {b:#04x}"));
    }
    panics
}

#[test]
fn no_prefix_or_mutation_panics() {
    let Some(dir) = shared("testdata") else {
        return;
    };
    let options = ReadOptions::default();
    for (seed, path) in files(&dir.join("bvh"), ".bvh").iter().enumerate() {
        let bytes = std::fs::read(path).unwrap();
        let panics = hostile_inputs(&bytes, seed as u64, &|b| {
            let _ = bvh::read_bytes(b, &options);
        });
        assert!(panics.is_empty(), "{}: {panics:?}", name(path));
    }
    for (seed, (asf_path, amc_path)) in acclaim_pairs(&dir.join("asf_amc")).iter().enumerate() {
        let (asf, amc) = (std::fs::read(asf_path).unwrap(), std::fs::read(amc_path).unwrap());
        let panics = hostile_inputs(&asf, 100 + seed as u64, &|b| {
            let _ = amc::read_amc(b, &amc, &options);
            let _ = amc::read_asf(b, &options);
        });
        assert!(panics.is_empty(), "{}: {panics:?}", name(asf_path));
        let panics = hostile_inputs(&amc, 200 + seed as u64, &|b| {
            let _ = amc::read_amc(&asf, b, &options);
        });
        assert!(panics.is_empty(), "{}: {panics:?}", name(amc_path));
    }
}

/// Frame counts of the training corpus, from its manifest.
fn manifest_frames(dir: &Path) -> HashMap<String, usize> {
    std::fs::read_to_string(dir.join("MANIFEST.tsv"))
        .unwrap()
        .lines()
        .skip(1)
        .filter_map(|l| {
            let c: Vec<&str> = l.split('\t').collect();
            Some((c[1].to_string(), c.get(6)?.parse().ok()?))
        })
        .collect()
}

#[test]
fn gzip_corpus_files_read_through_the_path_api() {
    let Some(dir) = shared("motions") else { return };
    let frames = manifest_frames(&dir);
    let options = ReadOptions::default();
    for sub in ["cmu_daz", "cmu_daz_acrnn"] {
        for path in files(&dir.join(sub), ".bvh.gz").iter().take(3) {
            let f = mocap_formats::read_skeletal(path, &options).unwrap_or_else(|e| panic!("{}: {e}", name(path)));
            assert_eq!(f.skeleton.len(), 43, "{}", name(path));
            assert_eq!(f.skeleton.joints.iter().filter(|j| j.end_site.is_some()).count(), 14);
            assert_eq!(f.source.unit, LengthUnit::Centimetre, "{}", name(path));
            let plain = name(path).trim_end_matches(".gz").to_string();
            assert_eq!(f.motion.frame_count(), frames[&plain], "{plain}");
        }
    }
    let cuts = dir.join("hdm05_cuts");
    let testdata_dg = dir.join("../testdata/asf_amc/hdm05_HDM_dg.asf");
    for actor in ["bd", "dg", "tr"] {
        let asf = if actor == "dg" { testdata_dg.clone() } else { cuts.join(format!("HDM_{actor}.asf.gz")) };
        let amcs = files(&cuts, ".amc.gz");
        for amc in amcs.iter().filter(|p| name(p).starts_with(&format!("HDM_{actor}_"))).take(2) {
            let f = mocap_formats::read_amc(amc, &asf, &options).unwrap_or_else(|e| panic!("{}: {e}", name(amc)));
            assert_eq!(f.skeleton.len(), 31);
            let plain = name(amc).trim_end_matches(".gz").to_string();
            assert_eq!(f.motion.frame_count(), frames[&plain], "{plain}");
        }
        let skeleton = mocap_formats::read_skeletal(&asf, &options).unwrap();
        assert_eq!(skeleton.motion.frame_count(), 1);
    }
    // A cut gzip stream is an error, not a panic or a silently short file.
    let gz = std::fs::read(files(&dir.join("cmu_daz"), ".bvh.gz").remove(0)).unwrap();
    for len in [2, 10, gz.len() / 2, gz.len() - 4] {
        let e = bvh::read_bytes(&gz[..len], &options).unwrap_err();
        assert!(e.to_string().contains("gzip"), "{e}");
    }
}

#[test]
fn write_skeletal_writes_plain_and_gzip_bvh() {
    let Some(dir) = shared("testdata/bvh") else {
        return;
    };
    let f = mocap_formats::read_skeletal(&dir.join("fairmotion_sinusoidal.bvh"), &ReadOptions::default()).unwrap();
    let tmp = tempfile::tempdir().unwrap();
    for file in ["out.bvh", "out.bvh.gz"] {
        let path = tmp.path().join(file);
        mocap_formats::write_skeletal(&f.skeleton, &f.motion, &path, &WriteOptions::default()).unwrap();
        let back =
            mocap_formats::read_skeletal(&path, &ReadOptions { unit: f.source.unit.into(), ..Default::default() })
                .unwrap();
        assert_eq!(back.motion.frame_count(), f.motion.frame_count());
        assert_eq!(back.skeleton.len(), f.skeleton.len());
    }
    let e = mocap_formats::write_skeletal(&f.skeleton, &f.motion, &tmp.path().join("x.trc"), &WriteOptions::default());
    assert!(matches!(e, Err(mocap_formats::Error::Unsupported { .. })));
}

/// Every file of the training corpus reads with the manifest's frame count; run with
/// `cargo test --release --test skeletal -- --ignored`.
#[test]
#[ignore]
fn whole_corpus_reads() {
    let Some(dir) = shared("motions") else { return };
    let frames = manifest_frames(&dir);
    let options = ReadOptions::default();
    let mut count = 0;
    for sub in ["cmu_daz", "cmu_daz_acrnn"] {
        for path in files(&dir.join(sub), ".bvh.gz") {
            let f = mocap_formats::read_skeletal(&path, &options).unwrap_or_else(|e| panic!("{}: {e}", name(&path)));
            let plain = name(&path).trim_end_matches(".gz").to_string();
            assert_eq!(f.motion.frame_count(), frames[&plain], "{plain}");
            count += 1;
        }
    }
    let cuts = dir.join("hdm05_cuts");
    // One cut is stored uncompressed, as `.AMC`.
    let amcs = files(&cuts, "").into_iter().filter(|p| {
        let n = name(p).to_ascii_lowercase();
        n.ends_with(".amc") || n.ends_with(".amc.gz")
    });
    for amc in amcs {
        let actor = &name(&amc)[4..6];
        let asf = match actor {
            "dg" => dir.join("../testdata/asf_amc/hdm05_HDM_dg.asf"),
            _ => cuts.join(format!("HDM_{actor}.asf.gz")),
        };
        let f = mocap_formats::read_amc(&amc, &asf, &options).unwrap_or_else(|e| panic!("{}: {e}", name(&amc)));
        let plain = name(&amc).trim_end_matches(".gz").to_string();
        assert_eq!(f.motion.frame_count(), frames[&plain], "{plain}");
        count += 1;
    }
    assert_eq!(count, 467);
}
