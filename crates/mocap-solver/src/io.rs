/*!
Every file the solver crate reads or writes, so the rest of it works on values in memory:
model folders of both solvers (and the models embedded in the binary), a network's weights
and metadata, training checkpoints, folders of training shards, and suit files.

# Folders
- MoCap-Solver: `model.json` (the [`SolverCard`]), `networks.bpk` (the four networks, f16),
  `reliability.bpk` + `reliability.json` (F_MR). The binary embeds `assets/mocap_solver` and,
  for the suits of [`SUIT_MODELS`], `assets/suit_models/<suit>`.
- Holden baseline: `model.json` (the [`ModelCard`]), `holden.bpk` + `holden.json`,
  `reliability.bpk` + `reliability.json` when the normalisation uses R2.

A network is `<name>.bpk` (burnpack weights) beside `<name>.json` (its size and
standardisations); a checkpoint is `<stage>.bpk` beside `<stage>.json` (step and seconds).
*/

use crate::baseline::{self, HoldenModel, ModelCard};
use crate::capture::Model;
use crate::data::TakeSet;
use crate::inference::{Aligned, HoldenNet, ModelError, Network, ReliabilityNet, SavedNetwork};
use crate::model::ResidualMlpConfig;
use crate::solver::{self, KIND, MocapSolverModel, Networks, SolverCard};
use burn::prelude::*;
use burn::store::{BurnpackStore, HalfPrecisionAdapter, ModuleSnapshot};
use mocap_synth::markerset::MarkerSet;
use mocap_synth::rig::Rig;
use mocap_synth::shard::ShardReader;
use std::path::Path;

/// A MoCap-Solver model folder compiled into the binary.
struct EmbeddedFolder {
    /// Where it was compiled from, below `assets/`, for messages.
    name: &'static str,
    card: &'static str,
    networks: &'static Aligned<[u8]>,
    reliability_card: &'static str,
    reliability: &'static Aligned<[u8]>,
}

/// The folder `assets/$dir`, compiled in.
macro_rules! embedded_folder {
    ($dir:literal) => {
        EmbeddedFolder {
            name: $dir,
            card: include_str!(concat!("../assets/", $dir, "/model.json")),
            networks: &Aligned(*include_bytes!(concat!("../assets/", $dir, "/networks.bpk"))),
            reliability_card: include_str!(concat!("../assets/", $dir, "/reliability.json")),
            reliability: &Aligned(*include_bytes!(concat!("../assets/", $dir, "/reliability.bpk"))),
        }
    };
}

static SOLVER: EmbeddedFolder = embedded_folder!("mocap_solver");

/// The shipped suits that have a model of their own, trained on synthetic takes of that
/// suit, and the folder each model was compiled from. The embedded model hands a capture
/// in one of them to that model: on their test splits these beat the one model with
/// calibration absorbing the suit (`bench/runs/2026-12-25-suit-models.md`,
/// `2026-12-25-truth-and-twins.md`).
pub const SUIT_MODELS: &[&str] = &["optitrack-baseline", "motion-analysis", "production53"];

static SUIT_FOLDERS: &[EmbeddedFolder] = &[
    embedded_folder!("suit_models/optitrack-baseline"),
    embedded_folder!("suit_models/motion-analysis"),
    embedded_folder!("suit_models/production53"),
];

fn half_precision() -> HalfPrecisionAdapter {
    HalfPrecisionAdapter::new().with_module("SkeletonLinear").with_module("SkeletonConv")
}

fn save_networks(nets: &Networks, path: &Path) -> Result<(), ModelError> {
    let mut store = BurnpackStore::from_file(path).overwrite(true).with_to_adapter(half_precision());
    nets.save_into(&mut store).map_err(|e| ModelError::Weights { path: path.to_owned(), message: e.to_string() })
}

fn load_networks(
    card: &SolverCard,
    mut store: BurnpackStore,
    path: &Path,
    device: &Device,
) -> Result<Networks, ModelError> {
    let mut nets = Networks::new(&card.shape(), &card.sizes, card.direct, device);
    store = store.with_from_adapter(half_precision());
    nets.load_from(&mut store).map_err(|e| ModelError::Weights { path: path.to_owned(), message: e.to_string() })?;
    Ok(nets)
}

fn parse_solver_card(json: &str, path: &Path) -> Result<SolverCard, ModelError> {
    let card: SolverCard =
        serde_json::from_str(json).map_err(|e| ModelError::Json { path: path.to_owned(), message: e.to_string() })?;
    if card.kind != KIND {
        return Err(ModelError::Incompatible(format!("{}: a {:?} model, not {KIND:?}", path.display(), card.kind)));
    }
    Ok(card)
}

impl MocapSolverModel {
    /// Saves the model folder (created if needed).
    ///
    /// # Errors
    /// If a file cannot be written.
    pub fn save(&self, dir: &Path) -> Result<(), ModelError> {
        std::fs::create_dir_all(dir).map_err(|source| ModelError::Io { path: dir.to_owned(), source })?;
        let card = dir.join("model.json");
        // Compact: a card is mostly standardisation vectors, which indenting doubles, and
        // the shipped models are held to a size budget.
        let json = serde_json::to_string(&self.card).expect("a model card serialises");
        std::fs::write(&card, json).map_err(|source| ModelError::Io { path: card, source })?;
        save_networks(&self.nets, &dir.join("networks.bpk"))?;
        self.reliability.0.save(&dir.join("reliability"))
    }

    /// Loads a model folder written by [`MocapSolverModel::save`].
    ///
    /// # Errors
    /// If a file is missing or malformed.
    pub fn load(dir: &Path) -> Result<MocapSolverModel, ModelError> {
        let path = dir.join("model.json");
        let json = std::fs::read_to_string(&path).map_err(|source| ModelError::Io { path: path.clone(), source })?;
        let card = parse_solver_card(&json, &path)?;
        let device = Device::flex();
        let bpk = dir.join("networks.bpk");
        let nets = load_networks(&card, BurnpackStore::from_file(&bpk), &bpk, &device)?;
        let reliability = ReliabilityNet(Network::load(&dir.join("reliability"))?);
        Ok(MocapSolverModel { card, nets, reliability, device, defers_to_suit_models: false })
    }

    /// The model shipped inside the binary.
    ///
    /// # Errors
    /// Never for a correctly built crate.
    pub fn embedded() -> Result<MocapSolverModel, ModelError> {
        Ok(MocapSolverModel { defers_to_suit_models: true, ..MocapSolverModel::from_embedded(&SOLVER)? })
    }

    /// The shipped model of the suit `name` (one of [`SUIT_MODELS`]), if it has one.
    ///
    /// # Errors
    /// Never for a correctly built crate.
    pub fn embedded_for_suit(name: &str) -> Result<Option<MocapSolverModel>, ModelError> {
        let Some(k) = SUIT_MODELS.iter().position(|suit| *suit == name) else {
            return Ok(None);
        };
        MocapSolverModel::from_embedded(&SUIT_FOLDERS[k]).map(Some)
    }

    fn from_embedded(folder: &EmbeddedFolder) -> Result<MocapSolverModel, ModelError> {
        let dir = Path::new("embedded").join(folder.name);
        let card = parse_solver_card(folder.card, &dir.join("model.json"))?;
        let device = Device::flex();
        let bpk = dir.join("networks.bpk");
        let nets = load_networks(&card, BurnpackStore::from_static(&folder.networks.0), &bpk, &device)?;
        let reliability = ReliabilityNet(Network::from_static(
            folder.reliability_card,
            &folder.reliability.0,
            &dir.join("reliability").to_string_lossy(),
        )?);
        Ok(MocapSolverModel { card, nets, reliability, device, defers_to_suit_models: false })
    }
}

static HOLDEN_WEIGHTS: &Aligned<[u8]> = &Aligned(*include_bytes!("../assets/holden/holden.bpk"));
static HOLDEN_RELIABILITY: &Aligned<[u8]> = &Aligned(*include_bytes!("../assets/holden/reliability.bpk"));

impl HoldenModel {
    /// Saves the model folder (created if needed).
    ///
    /// # Errors
    /// If a file cannot be written.
    pub fn save(&self, dir: &Path) -> Result<(), ModelError> {
        std::fs::create_dir_all(dir).map_err(|source| ModelError::Io { path: dir.to_owned(), source })?;
        let card = dir.join("model.json");
        let json = serde_json::to_string(&self.card).expect("a model card serialises");
        std::fs::write(&card, json).map_err(|source| ModelError::Io { path: card, source })?;
        self.net.0.save(&dir.join("holden"))?;
        if let Some(r) = &self.reliability {
            r.0.save(&dir.join("reliability"))?;
        }
        Ok(())
    }

    /// Loads a model folder written by [`HoldenModel::save`].
    ///
    /// # Errors
    /// If a file is missing or malformed, or the card is not a Holden model's.
    pub fn load(dir: &Path) -> Result<HoldenModel, ModelError> {
        let path = dir.join("model.json");
        let json = std::fs::read_to_string(&path).map_err(|source| ModelError::Io { path: path.clone(), source })?;
        let card = parse_holden_card(&json, &path)?;
        let net = HoldenNet(Network::load(&dir.join("holden"))?);
        let reliability = if dir.join("reliability.json").exists() {
            Some(ReliabilityNet(Network::load(&dir.join("reliability"))?))
        } else {
            None
        };
        HoldenModel::checked(card, net, reliability)
    }

    /// The model shipped inside the binary (trained on the shared motions; its card says how).
    ///
    /// # Errors
    /// Never for a correctly built crate; the bytes are checked like a folder's.
    pub fn embedded() -> Result<HoldenModel, ModelError> {
        let card = parse_holden_card(include_str!("../assets/holden/model.json"), Path::new("embedded/model.json"))?;
        let net = HoldenNet(Network::from_static(
            include_str!("../assets/holden/holden.json"),
            &HOLDEN_WEIGHTS.0,
            "embedded/holden",
        )?);
        let reliability = ReliabilityNet(Network::from_static(
            include_str!("../assets/holden/reliability.json"),
            &HOLDEN_RELIABILITY.0,
            "embedded/reliability",
        )?);
        HoldenModel::checked(card, net, Some(reliability))
    }
}

fn parse_holden_card(json: &str, path: &Path) -> Result<ModelCard, ModelError> {
    let card: ModelCard =
        serde_json::from_str(json).map_err(|e| ModelError::Json { path: path.to_owned(), message: e.to_string() })?;
    if card.kind != baseline::KIND {
        return Err(ModelError::Incompatible(format!(
            "{}: a {:?} model, not a Holden baseline ({:?})",
            path.display(),
            card.kind,
            baseline::KIND
        )));
    }
    Ok(card)
}

impl Model {
    /// Loads a model folder of either kind (its `model.json` says which).
    ///
    /// # Errors
    /// If the folder does not hold a model.
    pub fn load(dir: &Path) -> Result<Model, ModelError> {
        let card = dir.join("model.json");
        let json = std::fs::read_to_string(&card).map_err(|source| ModelError::Io { path: card.clone(), source })?;
        let kind: serde_json::Value =
            serde_json::from_str(&json).map_err(|e| ModelError::Json { path: card.clone(), message: e.to_string() })?;
        match kind.get("kind").and_then(|k| k.as_str()) {
            Some(baseline::KIND) => Ok(Model::Holden(Box::new(HoldenModel::load(dir)?))),
            Some(solver::KIND) => Ok(Model::MocapSolver(Box::new(MocapSolverModel::load(dir)?))),
            other => Err(ModelError::Incompatible(format!(
                "{}: unknown model kind {other:?} (expected {:?} or {:?})",
                card.display(),
                solver::KIND,
                baseline::KIND
            ))),
        }
    }
}

impl Network {
    /// Saves `<path>.bpk` (weights) and `<path>.json` (size and standardisations).
    ///
    /// # Errors
    /// If either file cannot be written.
    pub fn save(&self, path: &Path) -> Result<(), ModelError> {
        let json = serde_json::to_string(&self.saved).expect("a network's metadata serialises");
        let json_path = path.with_extension("json");
        std::fs::write(&json_path, json).map_err(|source| ModelError::Io { path: json_path.clone(), source })?;
        let bpk = path.with_extension("bpk");
        let mut store = BurnpackStore::from_file(&bpk).overwrite(true);
        self.model.save_into(&mut store).map_err(|e| ModelError::Weights { path: bpk, message: e.to_string() })
    }

    /// Loads what [`Network::save`] wrote.
    ///
    /// # Errors
    /// If a file is missing or does not hold a network.
    pub fn load(path: &Path) -> Result<Network, ModelError> {
        let json_path = path.with_extension("json");
        let json =
            std::fs::read_to_string(&json_path).map_err(|source| ModelError::Io { path: json_path.clone(), source })?;
        let bpk = path.with_extension("bpk");
        Network::from_parts(&json, BurnpackStore::from_file(&bpk), &json_path, &bpk)
    }

    /// Loads a network compiled into the binary (`include_bytes!` of the two files).
    ///
    /// # Errors
    /// If the bytes do not hold a network; `name` says which in the message.
    pub fn from_static(json: &str, weights: &'static [u8], name: &str) -> Result<Network, ModelError> {
        let path = Path::new(name);
        Network::from_parts(
            json,
            BurnpackStore::from_static(weights),
            &path.with_extension("json"),
            &path.with_extension("bpk"),
        )
    }

    fn from_parts(json: &str, mut store: BurnpackStore, json_path: &Path, bpk: &Path) -> Result<Network, ModelError> {
        let saved: SavedNetwork = serde_json::from_str(json)
            .map_err(|e| ModelError::Json { path: json_path.to_owned(), message: e.to_string() })?;
        let device = Device::flex();
        let mut model = ResidualMlpConfig::new(saved.input, saved.output)
            .with_hidden(saved.hidden)
            .with_blocks(saved.blocks)
            .init(&device);
        model
            .load_from(&mut store)
            .map_err(|e| ModelError::Weights { path: bpk.to_owned(), message: e.to_string() })?;
        Ok(Network { model, saved, device })
    }

    /// The network saved at `path` by [`Network::save`], if its metadata is there.
    ///
    /// # Errors
    /// If it is there but does not load.
    pub fn load_if_saved(path: &Path) -> Result<Option<Network>, ModelError> {
        if path.with_extension("json").exists() { Network::load(path).map(Some) } else { Ok(None) }
    }
}

/// Creates a folder and its parents.
///
/// # Errors
/// If it cannot be created.
pub(crate) fn create_dir(dir: &Path) -> Result<(), ModelError> {
    std::fs::create_dir_all(dir).map_err(|source| ModelError::Io { path: dir.to_owned(), source })
}

/// Loads a checkpoint written by [`save_checkpoint`] into `model`: the step it was saved at
/// and the seconds trained by then, or `None` when there is none that loads.
pub(crate) fn load_checkpoint<M: Module>(model: &mut M, path: &Path) -> Option<(usize, f64)> {
    let json = std::fs::read_to_string(path.with_extension("json")).ok()?;
    let state = serde_json::from_str::<serde_json::Value>(&json).ok()?;
    let mut store = BurnpackStore::from_file(path.with_extension("bpk"));
    model.load_from(&mut store).ok()?;
    Some((state["step"].as_u64().unwrap_or(0) as usize, state["seconds"].as_f64().unwrap_or(0.0)))
}

/// Saves a checkpoint: `<path>.bpk` (the module) and `<path>.json` (step and seconds).
///
/// # Errors
/// If a file cannot be written.
pub(crate) fn save_checkpoint<M: Module>(model: &M, path: &Path, step: usize, seconds: f64) -> Result<(), ModelError> {
    let bpk = path.with_extension("bpk");
    let mut store = BurnpackStore::from_file(&bpk).overwrite(true);
    model.save_into(&mut store).map_err(|e| ModelError::Weights { path: bpk, message: e.to_string() })?;
    let json = serde_json::json!({ "step": step, "seconds": seconds }).to_string();
    let json_path = path.with_extension("json");
    std::fs::write(&json_path, json).map_err(|source| ModelError::Io { path: json_path, source })
}

impl TakeSet {
    /// Reads every `*.mcshard` file of `dir` (sorted by name).
    pub fn load_dir(dir: &Path) -> Result<TakeSet, String> {
        let mut files: Vec<_> = std::fs::read_dir(dir)
            .map_err(|e| format!("{}: {e}", dir.display()))?
            .filter_map(|e| e.ok().map(|e| e.path()))
            .filter(|p| p.extension().is_some_and(|x| x == "mcshard"))
            .collect();
        files.sort();
        let mut meta = None;
        let mut takes = Vec::new();
        for file in &files {
            let bytes = std::fs::File::open(file).map_err(|e| format!("{}: {e}", file.display()))?;
            let shard =
                ShardReader::read(std::io::BufReader::new(bytes)).map_err(|e| format!("{}: {e}", file.display()))?;
            meta.get_or_insert(shard.meta);
            takes.extend(shard.takes);
        }
        let meta = meta.ok_or_else(|| format!("{}: no .mcshard files", dir.display()))?;
        Ok(TakeSet { meta, takes })
    }
}

/// A suit by name (one of [`MarkerSet::shipped`], case aside) or as a suit file on `body24`
/// (format in [`mocap_synth::markerset`]).
///
/// # Errors
/// If `name_or_path` is neither a shipped suit nor a readable, valid suit file.
pub fn read_suit(name_or_path: &str) -> Result<MarkerSet, ModelError> {
    let shipped = MarkerSet::shipped();
    if let Some(set) = shipped.iter().find(|s| s.name.eq_ignore_ascii_case(name_or_path)) {
        return Ok(set.clone());
    }
    let path = Path::new(name_or_path);
    if !path.exists() {
        let names: Vec<&str> = shipped.iter().map(|s| s.name.as_str()).collect();
        return Err(ModelError::Incompatible(format!(
            "suit {name_or_path:?} is neither a shipped suit ({}) nor a file",
            names.join(", ")
        )));
    }
    let json = std::fs::read_to_string(path).map_err(|source| ModelError::Io { path: path.to_owned(), source })?;
    MarkerSet::from_json(&json, &Rig::body24())
        .map_err(|e| ModelError::Json { path: path.to_owned(), message: format!("not a usable suit: {e}") })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn each_suit_model_takes_its_suits_markers_in_order() {
        let suits = MarkerSet::shipped();
        assert_eq!(SUIT_MODELS.len(), SUIT_FOLDERS.len());
        for name in SUIT_MODELS {
            let model = MocapSolverModel::embedded_for_suit(name).unwrap().expect("a shipped suit model");
            assert!(!model.defers_to_suit_models);
            let suit = suits.iter().find(|s| s.name == *name).unwrap_or_else(|| panic!("{name}: no shipped suit"));
            let names: Vec<&str> = suit.markers.iter().map(|m| m.name.as_str()).collect();
            assert_eq!(model.card.marker_names, names, "{name}");
        }
        assert!(MocapSolverModel::embedded_for_suit("cmu41").unwrap().is_none());
        assert!(MocapSolverModel::embedded().unwrap().defers_to_suit_models);
    }

    /// #24: the shipped models, at most 60 MB in all (the binary, the C library and the
    /// Blender zip carry every one).
    #[test]
    fn the_shipped_models_fit_their_budget() {
        fn bytes(dir: &Path) -> u64 {
            std::fs::read_dir(dir)
                .unwrap()
                .map(|entry| {
                    let entry = entry.unwrap();
                    let kind = entry.file_type().unwrap();
                    if kind.is_dir() { bytes(&entry.path()) } else { entry.metadata().unwrap().len() }
                })
                .sum()
        }
        let total = bytes(&Path::new(env!("CARGO_MANIFEST_DIR")).join("assets"));
        assert!(total <= 60_000_000, "the shipped models take {:.1} MB", total as f64 / 1e6);
    }
}
