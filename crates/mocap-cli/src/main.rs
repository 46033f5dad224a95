//! The `mocap` command: a thin shell over `mocap-formats`, `mocap-synth`, `mocap-solver` and
//! `mocap-retarget`.
//! Each subcommand lives in `cmd/`, rendering in `output.rs`; exit codes are decided here.

mod cmd;
mod dataset;
mod output;
mod plot;

use clap::{Args, Parser, Subcommand};
use mocap_core::{LengthUnit, UpAxis};
use std::path::PathBuf;
use std::process::ExitCode;

/// Inspect, convert and solve motion-capture files; make training data, train and evaluate
/// solvers.
///
/// Internally everything is metres, right-handed, Z up, seconds. Readers convert from
/// what a file declares; `--units` and `--up` override it when a file lies or says
/// nothing (TRC and BVH declare no axes, some C3D files no units).
#[derive(Parser, Debug)]
#[command(name = "mocap", version, about, long_about, max_term_width = 100)]
struct Cli {
    #[command(subcommand)]
    command: Command,
    /// Do not print warnings about odd but readable input.
    #[arg(long, short, global = true)]
    quiet: bool,
}

#[derive(Subcommand, Debug)]
enum Command {
    /// Show what is in a file: rate, frames, markers, analog channels, events, joints.
    Info(InfoArgs),
    /// Convert between formats, chosen by extension.
    ///
    /// Reads .c3d .trc .bvh .bvh.gz .asf .amc (with --skeleton) .gltf .glb .fbx; writes
    /// .c3d .trc .bvh .gltf .glb .fbx. Markers go to marker files or, as animated nodes,
    /// to .glb/.gltf/.fbx; skeletons to .bvh/.glb/.gltf/.fbx. The input is never
    /// overwritten, and the output is written to a temporary file and renamed into
    /// place only when complete.
    #[command(after_help = "Examples:\n  mocap convert take.c3d take.trc --to-units m\n  \
                            mocap convert 02_01.bvh.gz walk.fbx --fps 30\n  \
                            mocap convert 11_01.amc --skeleton 11.asf walk.bvh\n  \
                            mocap convert take.c3d markers.glb")]
    Convert(ConvertArgs),
    /// Make synthetic training data from a motion library: retargeted onto the body24 rig,
    /// many bodies with several marker suits each, markers skinned and corrupted.
    ///
    /// Writes OUT/train-000.mcshard, val-000..., test-000... (the layout is in the
    /// mocap_synth::shard docs; at most --shard-mib each) and OUT/manifest.json (settings,
    /// counts, which motions and subjects are in which split). Subjects and motions are
    /// split by seed, and a take belongs to a split only when its subject and motion both
    /// do, so test bodies and motions are never trained on. Deterministic: the same seed,
    /// options and motion files give the same files, byte for byte.
    #[command(after_help = "Examples:\n  \
                            mocap synth --motions motions/ --out data/ --subjects 400\n  \
                            mocap synth --motions motions/ --asf-dir skeletons/ --markerset my_suit.json --out data/\n  \
                            mocap synth --motions motions/ --out look/ --subjects 5 --preview 3 --holden --sigma-s 0.2")]
    Synth(Box<cmd::synth::SynthArgs>),
    /// Train MoCap-Solver (default) or the Holden 2018 baseline on synthetic shards.
    ///
    /// MoCap-Solver: trains the marker-reliability network F_MR, cuts every training take
    /// into windows (16 frames, see --window; twice, half a window apart), cleans them of
    /// outliers (O2) and registers them (R2), then trains the template-skeleton,
    /// marker-configuration and motion autoencoders and finally the solver that predicts
    /// their codes from raw markers, with a progress bar; every stage is checkpointed, and
    /// running the same command again after an interruption resumes. Holden (--solver holden): F_MR and the
    /// per-frame residual network from normalised markers and the marker configuration to
    /// global joint transforms. Either writes a model folder that `mocap solve --model` and
    /// `mocap eval --model` read.
    #[command(after_help = "Examples:\n  \
                            mocap train --data data/ --out ms/ --minutes 60\n  \
                            mocap train --data data/ --out ms32/ --window 32 --minutes 10\n  \
                            mocap train --data data/ --out holden/ --solver holden --minutes 60\n  \
                            mocap train --data data/ --out small/ --solver holden --hidden 256 --blocks 2 --steps 3000\n  \
                            mocap train --data data/ --out o1r1/ --solver holden --outliers o1 --registration r1")]
    Train(Box<cmd::train::TrainArgs>),
    /// Evaluate solvers on held-out synthetic takes, side by side on the same corrupted input.
    ///
    /// The test takes' raw markers are made afresh from their clean markers with Holden's
    /// corruption at the paper's parameters (sigma_o 0.1, sigma_s 0.1, sigma_i 0.3 m), seeded,
    /// so every solver sees the same input. Reports JPE (mm), JOE (degrees, global
    /// rotations), MPE (mm), the share of frames whose mean marker error exceeds 30 mm, the
    /// bone-length standard deviation and the joint jitter (acceleration error).
    #[command(after_help = "Examples:\n  \
                            mocap eval --data data/\n  \
                            mocap eval --data data/ --model holden/ --baseline holden --report eval.md --plot hist.png\n  \
                            mocap eval --data data/ --sweep occlusion --max-takes 60 --plot occlusion.png\n  \
                            mocap eval --data data/ --grid --protocol ours --max-takes 60 --plot grid.png")]
    Eval(Box<cmd::eval::EvalArgs>),
    /// Solve a labelled marker capture into a skeleton animation (MoCap-Solver by default).
    ///
    /// The suit is the shipped one whose markers the capture's labels name most (or
    /// --markerset); its markers fill the model inputs they stand for, and every marker is
    /// placed on its segment from the take. Each window of frames is cleaned of outliers (missing and implausible markers are
    /// re-placed from the distances between markers) and registered to the rest layout of the
    /// reference markers with the marker-reliability network. MoCap-Solver then predicts the
    /// take's skeleton, marker configuration and motion, fits every frame's pose to the
    /// captured markers and calibrates the skeleton and marker offsets on the take; the Holden
    /// baseline (--solver holden) solves frame by frame with the mean marker configuration.
    /// The capture is solved at the model's rate and the animation resampled back to the
    /// capture's. With --out-dir, many takes are solved in parallel as a batch: one progress
    /// bar, a line per take, a summary table (and --report JSON); a take that fails is
    /// reported and the rest go on, and the exit status is 1 if any failed.
    #[command(after_help = "Examples:\n  \
                            mocap solve formats-testdata/solve/synthetic_cmu41_martial_raw.c3d martial.bvh\n  \
                            mocap solve take.c3d take.fbx --model holden/\n  \
                            mocap solve take.trc take.glb --units mm\n  \
                            mocap solve pig.c3d pig.fbx --markerset plug-in-gait\n  \
                            mocap solve take.c3d take.fbx --markerset formats-testdata/suits/segments_only.json\n  \
                            mocap solve takes/ --out-dir solved/ --format fbx --report batch.json\n  \
                            mocap solve shoot/*.c3d --out-dir solved/ --skip-existing --jobs 2\n  \
                            mocap solve archive/ --out-dir solved/ --shard 3/16")]
    Solve(cmd::solve::SolveArgs),
    /// Carry an animation onto the animator's own character (any skeleton we read).
    ///
    /// The character's bones are found by name (HumanIK/Mixamo, Unreal, Rigify, Character
    /// Creator, Daz, Biped, CMU/Acclaim, SMPL, body24; --map for others) and its trunk from
    /// where the limbs meet; each mapped bone's rest direction is aligned with the source's
    /// (a T-pose and an A-pose character get the same motion), world rotations are carried
    /// frame by frame, the root travels as far as leg length says, and feet that stand in
    /// the source stand on the character (two-bone IK on the legs). No bone length changes.
    /// The output keeps the character's joint names, hierarchy and rest pose; bones with
    /// nothing to follow (twists, fingers, props) keep their rest pose and are listed. A
    /// table of which joint went where is printed.
    #[command(after_help = "Examples:\n  \
                            mocap retarget walk.bvh walk_on_hero.fbx --onto hero.fbx\n  \
                            mocap retarget 02_01.amc --skeleton 02.asf run.glb --onto mannequin.glb\n  \
                            mocap retarget take.bvh out.fbx --onto robot.glb --map robot_map.json\n  \
                            mocap solve take.c3d hero.fbx --onto hero.fbx")]
    Retarget(cmd::retarget::RetargetArgs),
}

/// Overrides for what the input file declares.
#[derive(Args, Debug, Clone, Copy)]
pub struct InputConventions {
    /// Length unit the input's coordinates are in, whatever it declares (and, for solve,
    /// whatever the labelled body's size suggests) [mm, cm, m, in, acclaim].
    #[arg(long, value_name = "UNIT")]
    pub units: Option<LengthUnit>,
    /// Axis that points up in the input, whatever it declares (and, for solve, whatever the
    /// labelled body suggests) [x, y, z].
    #[arg(long, value_name = "AXIS")]
    pub up: Option<UpAxis>,
}

#[derive(Args, Debug)]
struct InfoArgs {
    /// The file to describe.
    file: PathBuf,
    /// Print one JSON object instead of a summary.
    #[arg(long)]
    json: bool,
    /// Also list every parameter (C3D groups such as POINT, ANALOG, FORCE_PLATFORM).
    #[arg(long)]
    parameters: bool,
    /// The ASF skeleton, when FILE is an AMC motion.
    #[arg(long, value_name = "ASF")]
    skeleton: Option<PathBuf>,
    #[command(flatten)]
    input: InputConventions,
}

#[derive(Args, Debug)]
struct ConvertArgs {
    /// The file to read.
    input: PathBuf,
    /// The file to write; its extension picks the format.
    output: PathBuf,
    /// The ASF skeleton, when INPUT is an AMC motion.
    #[arg(long, value_name = "ASF")]
    skeleton: Option<PathBuf>,
    #[command(flatten)]
    input_conventions: InputConventions,
    /// Length unit to write [mm, cm, m, in, acclaim] (default: the input's).
    #[arg(long, value_name = "UNIT")]
    to_units: Option<LengthUnit>,
    /// Up axis to write [x, y, z] (default: the input's, or the output format's own).
    #[arg(long, value_name = "AXIS")]
    to_up: Option<UpAxis>,
    /// Store C3D coordinates as 16-bit integers instead of floats (half the size).
    #[arg(long)]
    int16: bool,
    /// Resample to this frame rate (linear for positions, slerp for rotations).
    #[arg(long, value_name = "FPS")]
    fps: Option<f64>,
}

fn main() -> ExitCode {
    // Rust ignores SIGPIPE, so a closed pipe (`mocap solve ... --truth | head -1`) made every
    // `println!` panic; a Unix tool ends quietly there instead.
    #[cfg(unix)]
    // SAFETY: setting a signal's disposition to its default before any thread starts.
    unsafe {
        libc::signal(libc::SIGPIPE, libc::SIG_DFL);
    }
    let cli = Cli::parse();
    let result = match cli.command {
        Command::Info(args) => cmd::info::run(&args, cli.quiet),
        Command::Convert(args) => cmd::convert::run(&args, cli.quiet),
        Command::Synth(args) => cmd::synth::run(&args, cli.quiet),
        Command::Train(args) => cmd::train::run(&args, cli.quiet),
        Command::Eval(args) => cmd::eval::run(&args, cli.quiet),
        Command::Solve(args) => cmd::solve::run(&args, cli.quiet),
        Command::Retarget(args) => cmd::retarget::run(&args, cli.quiet),
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("mocap: error: {}", one_line(&e));
            ExitCode::FAILURE
        }
    }
}

/// The error and its causes in one line, each said once: a formats error names its file
/// and the OS error it wraps, so a cause the line already holds is left out, and a cause
/// that starts by naming what the line already named keeps only the rest.
fn one_line(e: &anyhow::Error) -> String {
    let mut line = String::new();
    for cause in e.chain() {
        let text = cause.to_string();
        if line.contains(&text) {
            continue;
        }
        let text = match text.split_once(": ") {
            Some((head, rest)) if line.contains(&format!("{head}: ")) => rest.to_string(),
            _ => text,
        };
        if !line.is_empty() {
            line.push_str(": ");
        }
        line.push_str(&text);
    }
    line
}

#[cfg(test)]
mod tests {
    #[test]
    fn errors_say_each_cause_once() {
        let io = std::io::Error::new(std::io::ErrorKind::NotFound, "No such file");
        let e = anyhow::Error::new(mocap_formats::Error::Io { path: Some("/x/a.glb".into()), source: io })
            .context("/x/a.glb: cannot write");
        assert_eq!(super::one_line(&e), "/x/a.glb: cannot write: No such file");
        let e = anyhow::anyhow!("bad value").context("a.json: not a corruption config");
        assert_eq!(super::one_line(&e), "a.json: not a corruption config: bad value");
    }
}
