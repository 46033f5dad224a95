//! Our writers against Blender's importers: every BVH in `../shared/testdata/bvh` and two
//! ASF/AMC takes are read with our readers, written as BVH, GLB and FBX with our writers,
//! imported by Blender (`tests/python/blender_pose.py`, bpy 4.5), and Blender's evaluated
//! world joint positions at five frames (first, quarters, last) are compared with our
//! forward kinematics ([`Motion::world_positions`]) within 0.1 mm. Blender's scene frame
//! rate must match ours within 1e-3 relative, and its imported key count our frame count.
//! Each original BVH is also imported as it is (format `src`, at the unit our reader
//! guessed), which checks our BVH reader against Blender's without our writer between.
//!
//! The interpreter comes from `MOCAP_TEST_PYTHON` (default `<repo>/.venv/bin/python`).
//! Without one that imports `bpy`, or without the test data, the test prints `SKIPPED: ...`
//! and passes, unless `MOCAP_REQUIRE_BLENDER=1`. A format whose writer is not there yet
//! (`write` returns `Error::Unsupported`) is skipped with a message.
//!
//! Both sides are in metres, Z up (Blender's world space is mocap-core's), so positions
//! compare directly. Joints are matched by name; bones Blender adds (end sites) are ignored.
//! Poses are sampled at Blender's key for each of our frames, and where that key lies is
//! checked apart: at `first + i`, or where a known Blender importer bug puts it (see
//! [`blender_key_frame`]; printed as a note, not a failure).

use mocap_core::{Motion, Skeleton, Vec3};
use mocap_formats::{Error, ReadOptions, Scene, WriteOptions};
use serde_json::Value;
use std::collections::VecDeque;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};
use std::process::Command;
use std::sync::Mutex;
use std::time::Instant;

/// Largest distance between Blender's joint and ours, in metres.
const TOLERANCE: f64 = 1e-4;

/// Blender processes run at once: each takes a core and a few hundred MB.
const WORKERS: usize = 2;

/// What Blender imports: the original BVH (`src`) and our writers' output.
const FORMATS: [&str; 4] = ["src", "bvh", "glb", "fbx"];

const AMC_PAIRS: [(&str, &str); 2] =
    [("hdm05_HDM_dg.asf", "hdm05_HDM_dg_06-03_03_120.amc"), ("cmu_11.asf", "cmu_11_01.amc")];

fn repo_root() -> PathBuf {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("../..");
    root.canonicalize().unwrap_or(root)
}

fn require_blender() -> bool {
    std::env::var("MOCAP_REQUIRE_BLENDER").is_ok_and(|v| v == "1")
}

/// Prints why the test does not run and passes, or fails when Blender was required.
fn skip(why: &str) {
    assert!(!require_blender(), "MOCAP_REQUIRE_BLENDER=1 but {why}");
    eprintln!("SKIPPED: Blender cross-check: {why}");
}

/// The interpreter, if it can import bpy.
fn find_python(root: &Path) -> Result<PathBuf, String> {
    let python = match std::env::var_os("MOCAP_TEST_PYTHON") {
        Some(p) if !p.is_empty() => PathBuf::from(p),
        _ => root.join(".venv/bin/python"),
    };
    let probe = Command::new(&python).args(["-c", "import bpy"]).output();
    match probe {
        Ok(out) if out.status.success() => Ok(python),
        Ok(out) => Err(format!(
            "{} cannot import bpy: {} (pip install -r tests/python/requirements.txt)",
            python.display(),
            String::from_utf8_lossy(&out.stderr).trim().lines().last().unwrap_or("")
        )),
        Err(e) => Err(format!("no Python at {}: {e} (set MOCAP_TEST_PYTHON)", python.display())),
    }
}

/// One take read by our readers.
struct Take {
    name: String,
    /// The original BVH and its unit in metres, as our reader read it.
    source: Option<(PathBuf, f64)>,
    skeleton: Skeleton,
    motion: Motion,
}

/// Frames compared: first, quarters, last.
fn sample_frames(n: usize) -> Vec<usize> {
    let mut f: Vec<usize> = [0, n / 4, n / 2, 3 * n / 4, n.saturating_sub(1)].into();
    f.dedup();
    f
}

/// One Blender import to check.
struct Job {
    take: usize,
    format: &'static str,
    file: PathBuf,
}

/// What one import gave, for the table.
#[derive(Default)]
struct Row {
    file: String,
    format: &'static str,
    status: String,
    joints: usize,
    max_err: f64,
    fps: String,
    frames: String,
    seconds: f64,
    /// Every disagreement; the first is shown.
    mismatches: Vec<String>,
    /// Known Blender quirks seen (not failures).
    notes: Vec<String>,
}

/// Where Blender 4.5 puts its key for our frame `i` when its importer's own arithmetic
/// is off, with why; `None` where it has no known quirk. Both are Blender bugs that show
/// only at a rate that is not a whole number (BVH `Frame Time: 0.008333` is 120.0048 fps),
/// for which Blender stores `fps = round(rate)`, `fps_base = fps / rate`:
/// - glTF (`io_scene_gltf2/blender/imp/animation_node.py`) turns seconds into frames with
///   `fps * fps_base` where the scene rate is `fps / fps_base`;
/// - FBX (`io_scene_fbx/import_fbx.py`, `blen_read_animations`) passes `scene.render.fps`,
///   the whole-number part, after setting the scene to the file's exact rate.
fn blender_key_frame(format: &str, v: &Value, i: usize, rate: f64) -> Option<(f64, &'static str)> {
    let first = v["frame_range"][0].as_f64()?;
    let fps = v["fps_int"].as_f64()?;
    let base = v["fps_base"].as_f64()?;
    let t = i as f64 / rate;
    match format {
        "glb" => Some((
            first + t * fps * base,
            "Blender's glTF importer converts seconds to frames at fps * fps_base, not fps / fps_base",
        )),
        "fbx" => Some((
            first + t * fps,
            "Blender's FBX importer converts key times at the whole-number scene fps, not fps / fps_base",
        )),
        _ => None,
    }
}

#[test]
fn blender_imports_match_our_forward_kinematics() {
    let started = Instant::now();
    let root = repo_root();
    let data = mocap_testdata::root().join("testdata");
    if mocap_testdata::shared("testdata/bvh").is_none() {
        return skip(&format!("no test data at {}", data.display()));
    }
    let python = match find_python(&root) {
        Ok(p) => p,
        Err(why) => return skip(&why),
    };
    let script = root.join("tests/python/blender_pose.py");

    let mut takes = Vec::new();
    let mut bvhs: Vec<PathBuf> = std::fs::read_dir(data.join("bvh"))
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().is_some_and(|e| e == "bvh"))
        .collect();
    bvhs.sort();
    for p in &bvhs {
        let f =
            mocap_formats::read_skeletal(p, &ReadOptions::default()).unwrap_or_else(|e| panic!("{}: {e}", p.display()));
        takes.push(Take {
            name: file_name(p),
            source: Some((p.clone(), f.source.unit.metres())),
            skeleton: f.skeleton,
            motion: f.motion,
        });
    }
    for (asf, amc) in AMC_PAIRS {
        let dir = data.join("asf_amc");
        let f = mocap_formats::read_amc(&dir.join(amc), &dir.join(asf), &ReadOptions::default())
            .unwrap_or_else(|e| panic!("{amc}: {e}"));
        takes.push(Take { name: amc.into(), source: None, skeleton: f.skeleton, motion: f.motion });
    }

    let tmp = tempfile::tempdir().unwrap();
    let mut jobs = VecDeque::new();
    let mut rows = Vec::new();
    for (t, take) in takes.iter().enumerate() {
        let stem = take.name.split('.').next().unwrap_or("take");
        if let Some((src, _)) = &take.source {
            jobs.push_back(Job { take: t, format: "src", file: src.clone() });
        }
        for format in &FORMATS[1..] {
            let format = *format;
            let file = tmp.path().join(format!("{stem}.{format}"));
            let scene = Scene { skeleton: Some((&take.skeleton, &take.motion)), markers: None };
            match mocap_formats::write(&scene, &file, &WriteOptions::default()) {
                Ok(()) => jobs.push_back(Job { take: t, format, file }),
                Err(Error::Unsupported { reason, .. }) => {
                    eprintln!("SKIPPED: {} as {format}: our writer says unsupported: {reason}", take.name);
                    rows.push(Row {
                        file: take.name.clone(),
                        format,
                        status: "SKIPPED (writer unsupported)".into(),
                        ..Row::default()
                    });
                }
                Err(e) => panic!("writing {} as {format}: {e}", take.name),
            }
        }
    }

    let queue = Mutex::new(jobs);
    let done = Mutex::new(Vec::new());
    std::thread::scope(|s| {
        for _ in 0..WORKERS {
            s.spawn(|| {
                loop {
                    let Some(job) = queue.lock().unwrap().pop_front() else { break };
                    let row = check(&python, &script, tmp.path(), &takes[job.take], &job);
                    done.lock().unwrap().push(row);
                }
            });
        }
    });
    rows.extend(done.into_inner().unwrap());
    rows.sort_by_key(|r| (takes.iter().position(|t| t.name == r.file), FORMATS.iter().position(|f| *f == r.format)));

    let mut table = String::from(
        "\nBlender 4.5 importers vs our FK (max error over 5 frames, all joints)\n\
         | file | format | joints | max err (mm) | fps ours / Blender | frames ours / Blender | s | status |\n\
         |---|---|---|---|---|---|---|---|\n",
    );
    for r in &rows {
        let _ = writeln!(
            table,
            "| {} | {} | {} | {:.5} | {} | {} | {:.1} | {} |",
            r.file,
            r.format,
            r.joints,
            r.max_err * 1e3,
            r.fps,
            r.frames,
            r.seconds,
            r.status
        );
    }
    for r in rows.iter().filter(|r| !r.notes.is_empty()) {
        let _ = writeln!(table, "note: {} as {}: {}", r.file, r.format, r.notes[0]);
    }
    let _ = writeln!(table, "total {:.1} s", started.elapsed().as_secs_f64());
    eprintln!("{table}");

    let failed: Vec<String> = rows
        .iter()
        .filter(|r| !r.mismatches.is_empty())
        .map(|r| format!("{} as {}: {} mismatch(es), first: {}", r.file, r.format, r.mismatches.len(), r.mismatches[0]))
        .collect();
    assert!(failed.is_empty(), "Blender disagrees:\n{}", failed.join("\n"));
}

fn file_name(p: &Path) -> String {
    p.file_name().unwrap().to_string_lossy().into_owned()
}

/// Imports one written file into Blender and compares.
fn check(python: &Path, script: &Path, tmp: &Path, take: &Take, job: &Job) -> Row {
    let t0 = Instant::now();
    let mut row = Row { file: take.name.clone(), format: job.format, ..Row::default() };
    let motion = &take.motion;
    let n = motion.frame_count();
    let frames = sample_frames(n);
    let list: Vec<String> = frames.iter().map(|f| f.to_string()).collect();
    let stem = take.name.split('.').next().unwrap_or("take");
    let json = tmp.join(format!("{stem}.{}.json", job.format));
    let mut cmd = Command::new(python);
    cmd.arg(script)
        .args(["--format", if job.format == "src" { "bvh" } else { job.format }])
        .arg(&job.file)
        .arg(&json)
        .args(["--frames", &list.join(",")])
        // Blender keeps its config and caches under the test's temporary folder.
        .env("BLENDER_USER_RESOURCES", tmp.join("blender/resources"))
        .env("XDG_CACHE_HOME", tmp.join("blender/cache"));
    if let (Some((_, scale)), "src") = (&take.source, job.format) {
        cmd.args(["--scale", &scale.to_string()]);
    }
    if job.format == "glb" {
        // glTF stores key times in seconds; Blender turns them into frames at the scene rate.
        cmd.args(["--fps", &motion.frame_rate.to_string()]);
    }
    let out = cmd.output().expect("run blender_pose.py");
    row.seconds = t0.elapsed().as_secs_f64();
    if !out.status.success() {
        let err = String::from_utf8_lossy(&out.stderr);
        let tail: Vec<&str> = err.trim().lines().rev().take(5).collect();
        row.status = "IMPORT FAILED".into();
        row.mismatches.push(format!(
            "blender_pose.py failed ({}): {}",
            out.status,
            tail.into_iter().rev().collect::<Vec<_>>().join(" / ")
        ));
        return row;
    }
    let v: Value = serde_json::from_slice(&std::fs::read(&json).unwrap()).unwrap();

    let fps = v["fps"].as_f64().unwrap_or(f64::NAN);
    row.fps = format!("{:.4} / {fps:.4}", motion.frame_rate);
    if job.format == "glb" {
        row.fps += " (set by us)";
    }
    // Written so that NaN (no fps in the JSON) counts as a mismatch.
    let fps_ok = (fps - motion.frame_rate).abs() <= 1e-3 * motion.frame_rate;
    if !fps_ok {
        row.mismatches
            .push(format!("fps: ours {} vs Blender {fps} ({} / {})", motion.frame_rate, v["fps_int"], v["fps_base"]));
    }
    let keys = v["key_count"].as_u64().unwrap_or(0) as usize;
    row.frames = format!("{n} / {keys}");
    if keys != n {
        row.mismatches
            .push(format!("frame count: ours {n} vs Blender {keys} keys (action frame range {})", v["frame_range"]));
    }

    let mut matched = std::collections::HashSet::new();
    for &f in &frames {
        let ours = motion.world_positions(&take.skeleton, f);
        let theirs = &v["frames"][f.to_string()];
        let sampled = &v["frame_map"][f.to_string()];
        // Poses are sampled at Blender's key for our frame; here we check where that key is.
        if let Some(k) = v["key_times"][f.to_string()].as_f64() {
            let first = v["frame_range"][0].as_f64().unwrap_or(f64::NAN);
            let right = first + f as f64;
            if (k - right).abs() > 1e-3 {
                match blender_key_frame(job.format, &v, f, motion.frame_rate) {
                    Some((at, why)) if (k - at).abs() <= 1e-3 => {
                        if row.notes.is_empty() {
                            row.notes.push(format!(
                                "frame {f}: Blender's key is at frame {k:.4}, not {right}: {why}; \
                                 poses are compared at Blender's key"
                            ));
                        }
                    }
                    _ => row.mismatches.push(format!(
                        "frame {f}: Blender's key {f} is at frame {k}, not at {right} (first key at {first})"
                    )),
                }
            }
        }
        for (j, joint) in take.skeleton.joints.iter().enumerate() {
            // Our BVH writer trims names; Blender keeps them otherwise.
            let Some(p) = theirs.get(&joint.name).or_else(|| theirs.get(joint.name.trim())) else {
                if f == frames[0] {
                    row.mismatches.push(format!("joint `{}` is missing in Blender", joint.name));
                }
                continue;
            };
            matched.insert(j);
            let b: Vec<f64> = p.as_array().unwrap().iter().map(|x| x.as_f64().unwrap()).collect();
            let o = ours[j];
            let err = dist(o, &b);
            row.max_err = row.max_err.max(err);
            let ok = err <= TOLERANCE; // NaN is not ok
            if !ok {
                row.mismatches.push(format!(
                    "frame {f} (Blender frame {sampled}), joint `{}`: ours [{:.6}, {:.6}, {:.6}] vs Blender [{:.6}, {:.6}, {:.6}] ({:.3} mm)",
                    joint.name,
                    o.x,
                    o.y,
                    o.z,
                    b[0],
                    b[1],
                    b[2],
                    err * 1e3
                ));
            }
        }
    }
    row.joints = matched.len();
    row.status = if !row.mismatches.is_empty() {
        format!("MISMATCH ({})", row.mismatches.len())
    } else if !row.notes.is_empty() {
        "ok (Blender timing quirk: note)".into()
    } else {
        "ok".into()
    };
    row
}

fn dist(o: Vec3, b: &[f64]) -> f64 {
    let d = [o.x as f64 - b[0], o.y as f64 - b[1], o.z as f64 - b[2]];
    (d[0] * d[0] + d[1] * d[1] + d[2] * d[2]).sqrt()
}

/// IsaacGym's CMU FBX exports end every chain in an end site (`LThumb_end`, ...); our glTF
/// writer keeps them as `<joint>_end` leaf joints, so Blender's import of our GLB gives
/// every bone the length its import of the source FBX gives (a thumb 0.92 long, not a
/// guessed 3.48). Bones with several children are not compared: each importer points
/// those at its own heuristic (FBX: 0.01, glTF: the children's mean).
#[test]
fn blender_keeps_end_bone_lengths_through_our_glb() {
    let root = repo_root();
    let source = mocap_testdata::root().join("testdata/fbx/isaacgym_cmu_07_01.fbx");
    if mocap_testdata::shared("testdata/fbx/isaacgym_cmu_07_01.fbx").is_none() {
        return skip(&format!("no test data at {}", source.display()));
    }
    let python = match find_python(&root) {
        Ok(p) => p,
        Err(why) => return skip(&why),
    };
    let script = root.join("tests/python/blender_pose.py");
    let tmp = tempfile::tempdir().unwrap();
    let take = mocap_formats::read_skeletal(&source, &ReadOptions::default()).unwrap();
    let glb = tmp.path().join("isaacgym.glb");
    let scene = Scene { skeleton: Some((&take.skeleton, &take.motion)), markers: None };
    mocap_formats::write(&scene, &glb, &WriteOptions::default()).unwrap();

    let rest = |format: &str, file: &Path| -> serde_json::Map<String, Value> {
        let json = tmp.path().join(format!("{format}.json"));
        let out = Command::new(&python)
            .arg(&script)
            .args(["--format", format])
            .arg(file)
            .arg(&json)
            .args(["--fps", &take.motion.frame_rate.to_string()])
            .env("BLENDER_USER_RESOURCES", tmp.path().join("blender/resources"))
            .env("XDG_CACHE_HOME", tmp.path().join("blender/cache"))
            .output()
            .expect("run blender_pose.py");
        assert!(out.status.success(), "{format}: {}", String::from_utf8_lossy(&out.stderr));
        let v: Value = serde_json::from_slice(&std::fs::read(&json).unwrap()).unwrap();
        v["rest"].as_object().cloned().unwrap_or_default()
    };
    let (theirs, ours) = (rest("fbx", &source), rest("glb", &glb));
    let length = |b: &Value| b["length"].as_f64().unwrap_or(f64::NAN);
    let mut compared = 0;
    let mut end_bones = 0;
    let mut failures = Vec::new();
    for (name, bone) in &theirs {
        let Some(mine) = ours.get(name) else {
            failures.push(format!("`{name}` is missing from Blender's import of our GLB"));
            continue;
        };
        if bone["children"].as_u64().unwrap_or(0) > 1 {
            continue;
        }
        compared += 1;
        end_bones += usize::from(name.ends_with("_end"));
        let (a, b) = (length(bone), length(mine));
        let same = (a - b).abs() <= 1e-4 * a.abs().max(1.0); // NaN is not the same
        if !same {
            failures.push(format!("`{name}`: {a:.5} from the FBX, {b:.5} from our GLB"));
        }
    }
    eprintln!("{compared} bones compared ({end_bones} end bones), {} in the FBX import", theirs.len());
    assert!(end_bones >= 5 && compared >= 30, "too few bones compared: {compared}, {end_bones} end bones");
    assert!(failures.is_empty(), "Blender's bone lengths differ:\n{}", failures.join("\n"));
}
