//! `mocap retarget`, and the `--onto` of `mocap solve`: a motion carried onto the
//! animator's own character by mocap_retarget::retarget, with the table of which bone went
//! where.

use anyhow::{Context, bail};
use clap::Args;
use mocap_core::{Motion, Skeleton};
use mocap_formats::{Format, ReadOptions, WriteOptions};
use mocap_retarget::{Options, Retargeted};
use std::collections::HashMap;
use std::path::{Path, PathBuf};

#[derive(Args, Debug)]
pub struct RetargetArgs {
    /// The motion to carry: .bvh, .bvh.gz, .fbx, .glb, .gltf, or .amc with --skeleton.
    pub input: PathBuf,
    /// The animation to write: .bvh, .fbx, .glb or .gltf, on the character's skeleton.
    pub output: PathBuf,
    #[command(flatten)]
    pub onto: OntoArgs,
    /// The .asf skeleton of an .amc INPUT.
    #[arg(long, value_name = "FILE.asf")]
    pub skeleton: Option<PathBuf>,
    /// A JSON map naming the parts of INPUT's joints the names do not tell (as --map).
    #[arg(long, value_name = "FILE.json")]
    pub source_map: Option<PathBuf>,
    /// Also draw a PNG of the character beside the source at a few frames (front and side).
    #[arg(long, value_name = "FILE.png")]
    pub picture: Option<PathBuf>,
}

/// The character to carry a motion onto, shared by `retarget` and `solve`.
#[derive(Args, Debug, Clone)]
pub struct OntoArgs {
    /// The character whose skeleton the motion goes onto: any skeleton file we read (.fbx,
    /// .glb, .gltf, .bvh, .asf). Its joint names, hierarchy and rest pose are kept, so the
    /// output applies to the character by name. Its rest pose is the file's first frame for
    /// FBX and glTF (a character without animation: its rest pose), the zero-rotation pose
    /// for BVH and ASF.
    #[arg(long = "onto", value_name = "CHARACTER")]
    pub character: Option<PathBuf>,
    /// A JSON map from the character's joint names to body24 parts, for joints the names do
    /// not tell, e.g. {"leg_joint_L_1": "left_hip", "leg_joint_L_2": "left_knee"} (parts:
    /// pelvis, spine1-3, neck, head, left_/right_ + collar, shoulder, elbow, wrist, hand,
    /// hip, knee, ankle, foot).
    #[arg(long, value_name = "FILE.json", requires = "character")]
    pub map: Option<PathBuf>,
    /// Do not pin the character's feet where the source's stand.
    #[arg(long, requires = "character")]
    pub no_foot_pinning: bool,
}

pub fn run(args: &RetargetArgs, quiet: bool) -> anyhow::Result<()> {
    let Some(character) = &args.onto.character else { bail!("retarget needs --onto CHARACTER") };
    check_output(&args.output, &[&args.input, character])?;
    if let Some(p) = &args.picture
        && [&args.input, character].iter().any(|i| p.exists() && same_file(i, p))
    {
        bail!("{}: refusing to overwrite an input", p.display());
    }
    let options = ReadOptions::default();
    let (_, contents) = super::load(&args.input, args.skeleton.as_deref(), &options)?;
    super::print_warnings(&args.input, super::warnings(&contents), quiet);
    let mocap_formats::Contents::Skeletal(source) = contents else {
        bail!("{}: holds markers, not a motion: solve it with `mocap solve --onto`", args.input.display())
    };
    let source_map = args.source_map.as_deref().map(read_map).transpose()?.unwrap_or_default();
    let (target, out) = onto(&source.skeleton, &source.motion, &args.onto, source_map, quiet)?;
    write(&target, &out.motion, &args.output)?;
    if let Some(path) = &args.picture {
        let title = format!("{} onto {}", args.input.display(), character.display());
        crate::plot::retarget_picture(path, (&source.skeleton, &source.motion), (&target, &out.motion), &title)?;
    }
    if !quiet {
        eprintln!(
            "retargeted {} frames at {} Hz onto {} into {}",
            out.motion.frame_count(),
            out.motion.frame_rate,
            character.display(),
            args.output.display()
        );
    }
    Ok(())
}

/// Refuses an output that is not an animation format or would overwrite an input.
pub fn check_output(output: &Path, inputs: &[&Path]) -> anyhow::Result<()> {
    if !Format::from_path(output).is_some_and(Format::is_animation_format) {
        bail!("{}: write the animation as .bvh, .fbx, .glb or .gltf", output.display());
    }
    for input in inputs {
        if output.exists() && same_file(input, output) {
            bail!("{}: refusing to overwrite an input", output.display());
        }
    }
    Ok(())
}

fn same_file(a: &Path, b: &Path) -> bool {
    matches!((a.canonicalize(), b.canonicalize()), (Ok(x), Ok(y)) if x == y)
}

/// Carries `motion` of `source` onto the character of `args` (which must name one),
/// printing the table of which joint went where unless `quiet`; returns the character's
/// skeleton in its rest pose and the retarget.
pub fn onto(
    source: &Skeleton,
    motion: &Motion,
    args: &OntoArgs,
    source_map: HashMap<String, String>,
    quiet: bool,
) -> anyhow::Result<(Skeleton, Retargeted)> {
    let path = args.character.as_deref().expect("a character");
    let target = read_character(path, quiet)?;
    let target_map = args.map.as_deref().map(read_map).transpose()?.unwrap_or_default();
    let options = Options { source_map, target_map, pin_feet: !args.no_foot_pinning };
    let out = mocap_retarget::retarget(source, motion, &target, &options)
        .with_context(|| format!("cannot retarget onto {}", path.display()))?;
    if !quiet {
        print_table(&out);
        let q = mocap_retarget::Quality::measure(source, motion, &target, &out.motion, &out.pairing, &out.contacts);
        println!(
            "bone directions off the source's by {:.2} degrees on average (at most {:.1}); feet slide {:.2} cm/s while standing (the source's {:.2}); bone lengths kept within {:.3} mm",
            q.direction_mean_deg, q.direction_max_deg, q.target_slide_cm_s, q.source_slide_cm_s, q.length_change_max_mm
        );
    }
    Ok((target, out))
}

/// The character's skeleton in its rest pose (see [`OntoArgs::character`]).
fn read_character(path: &Path, quiet: bool) -> anyhow::Result<Skeleton> {
    let file = mocap_formats::read_skeletal(path, &ReadOptions::default()).map_err(|e| super::with_path(e, path))?;
    super::print_warnings(path, &file.warnings, quiet);
    if file.skeleton.is_empty() {
        bail!("{}: holds no skeleton", path.display());
    }
    let rests_in_motion = matches!(Format::from_path(path), Some(Format::Fbx | Format::Gltf | Format::Glb));
    if rests_in_motion && file.motion.frame_count() > 0 {
        if file.motion.frame_count() > 1 && !quiet {
            eprintln!(
                "mocap: warning: {}: the character is animated: its first frame is taken as its rest pose",
                path.display()
            );
        }
        Ok(mocap_retarget::rest_pose_of(&file.skeleton, &file.motion, 0))
    } else {
        Ok(file.skeleton)
    }
}

/// A JSON map: an object from joint names to body24 parts.
fn read_map(path: &Path) -> anyhow::Result<HashMap<String, String>> {
    let text = std::fs::read_to_string(path).with_context(|| format!("{}: cannot read", path.display()))?;
    serde_json::from_str(&text).with_context(|| {
        format!("{}: not a joint map (a JSON object from joint names to body24 parts)", path.display())
    })
}

fn print_table(out: &Retargeted) {
    let width = out.table.iter().map(|(n, _, _)| n.len()).max().unwrap_or(0).max(12);
    println!("{:width$}  {:18}  source joint", "target joint", "part");
    for (name, part, source) in &out.table {
        if let (Some(part), Some(source)) = (part, source) {
            println!("{name:width$}  {part:18}  {source}");
        }
    }
    if !out.unmapped.is_empty() {
        println!("{} joints keep their rest pose (nothing to follow): {}", out.unmapped.len(), out.unmapped.join(", "));
    }
    let stands = out.contacts.iter().map(|c| c.iter().filter(|&&x| x).count()).collect::<Vec<_>>();
    println!(
        "root travel scaled by {:.3} (leg length); feet pinned in {} + {} frames (left + right)",
        out.scale, stands[0], stands[1]
    );
}

/// Writes the character's animation atomically (the writers do).
pub fn write(target: &Skeleton, motion: &Motion, path: &Path) -> anyhow::Result<()> {
    let scene = mocap_formats::Scene { skeleton: Some((target, motion)), markers: None };
    mocap_formats::write(&scene, path, &WriteOptions::default())
        .with_context(|| format!("{}: cannot write", path.display()))
}
