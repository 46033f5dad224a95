/*!
Which suit a capture wears, and how its markers reach a model trained on another.

A suit is a [`MarkerSet`]: each marker's names (its label and the vendors' other
spellings), its segment and, where known, its place. [`choose_suit`] scores every shipped
suit by how many of the capture's labels it names and takes the best; [`match_suit`]
matches one the user forced. Labels match case aside, with any `Subject:` prefix dropped
and, failing that, any `Skeleton_`-style prefix (OptiTrack Motive exports both); where a
label is repeated, the column with the most positions wins.

The shipped models were trained on one suit (`cmu41`). Another suit's marker fills a
model input where its file says it `stands_for` that model marker (Plug-in Gait's LASI
for cmu41's LFWT), or carries its name; an input still empty takes the suit's nearest
placed marker on the same segment, within [`STAND_IN_REACH`] (a stand-in: the
production suit's outer wrist LOWR for cmu41's LWRA, 86 mm away). The network solves from
the inputs filled, and the per-take fit then works on every marker of the suit, each placed
on its segment from the take itself ([`crate::refine::place_markers`]). So a suit needs no
training of its own, only enough of the model's inputs, its reference markers among them,
to start from.
*/

use crate::inference::ModelError;
use mocap_core::{MarkerTake, split_subject};
use mocap_synth::markerset::{Marker, MarkerSet};

/// How far (metres) a suit marker may sit from a model marker on the same segment and
/// still fill its input when no marker names it. The network was trained on markers
/// shifted along the skin, and a shifted input beats an empty one: on the synthetic
/// validation splits, stand-ins up to this far took the production suit from 13.9 to 11.1
/// mm JPE and Qualisys's from 18.2 to 11.3; nothing changed between 0.16 and 0.25 m
/// (`bench/runs/2026-12-24-stand-ins.md`).
pub const STAND_IN_REACH: f32 = 0.15;

/// A model needs at least this share of its inputs filled by a suit to start a solve.
pub const MIN_INPUT_SHARE: f32 = 1.0 / 3.0;

/// A model needs at least this many of its reference markers (the registration's rigid
/// frame needs three points).
pub const MIN_REFERENCES: usize = 3;

/// A capture's labels matched to a suit, and the suit to a model's inputs.
#[derive(Clone, Debug)]
pub struct SuitMatch {
    /// The suit.
    pub suit: MarkerSet,
    /// Whether the user named it (else [`choose_suit`] chose it).
    pub forced: bool,
    /// For each suit marker, the capture column that holds it.
    pub columns: Vec<Option<usize>>,
    /// For each model marker, the suit marker that fills its input.
    pub inputs: Vec<Option<usize>>,
    /// Of the shipped suits, each one's name and how many of its markers the capture has,
    /// best first (empty when forced).
    pub ranking: Vec<(String, usize)>,
}

impl SuitMatch {
    /// Suit markers the capture has.
    pub fn matched_count(&self) -> usize {
        self.columns.iter().flatten().count()
    }

    /// Model inputs a capture marker fills.
    pub fn filled_inputs(&self) -> usize {
        self.inputs.iter().zip(0..).filter(|(k, _)| k.is_some_and(|k| self.columns[k].is_some())).count()
    }

    /// The suit's markers the capture lacks.
    pub fn missing(&self) -> Vec<String> {
        self.suit.markers.iter().zip(&self.columns).filter(|(_, c)| c.is_none()).map(|(m, _)| m.name.clone()).collect()
    }

    /// `(suit marker, capture label)` of each marker found.
    pub fn matched(&self, labels: &[String]) -> Vec<(String, String)> {
        self.suit
            .markers
            .iter()
            .zip(&self.columns)
            .filter_map(|(m, c)| c.map(|c| (m.name.clone(), labels[c].clone())))
            .collect()
    }

    /// Capture labels that are no marker of the suit.
    pub fn ignored(&self, labels: &[String]) -> Vec<String> {
        (0..labels.len()).filter(|c| !self.columns.contains(&Some(*c))).map(|c| labels[c].clone()).collect()
    }

    /// `(suit marker, model marker)` of each input a capture marker fills as a stand-in
    /// ([`stand_ins`]): neither named like the model marker nor standing for it.
    pub fn stand_ins(&self, model_markers: &[String]) -> Vec<(String, String)> {
        self.inputs
            .iter()
            .zip(model_markers)
            .filter_map(|(&input, name)| {
                let marker = &self.suit.markers[input?];
                self.columns[input?]?;
                (!names_input(marker, name)).then(|| (marker.name.clone(), name.clone()))
            })
            .collect()
    }

    /// For each suit marker, the model input it fills.
    pub fn inputs_of_markers(&self) -> Vec<Option<usize>> {
        (0..self.suit.markers.len()).map(|k| self.inputs.iter().position(|&i| i == Some(k))).collect()
    }
}

/// Matches `take`'s labels to `suit`, and the suit's markers to `model_markers` (the
/// model's inputs, in its order).
pub fn match_suit(suit: &MarkerSet, model_markers: &[String], take: &MarkerTake, forced: bool) -> SuitMatch {
    let columns = suit.markers.iter().map(|m| best_column(take, |label| m.is_called(label))).collect();
    let inputs = match_suit_names(suit, model_markers);
    SuitMatch { suit: suit.clone(), forced, columns, inputs, ranking: Vec::new() }
}

/// For each of `model_markers` (the model's inputs, in its order), the marker of `suit`
/// that fills it: the one that says it `stands_for` it, else one named like it that stands
/// for no other, else a stand-in ([`stand_ins`]). A suit with the model's own markers (a
/// model trained on it) fills each input with its namesake.
pub fn match_suit_names(suit: &MarkerSet, model_markers: &[String]) -> Vec<Option<usize>> {
    let namesakes: Vec<Option<usize>> =
        model_markers.iter().map(|name| suit.markers.iter().position(|m| m.name.eq_ignore_ascii_case(name))).collect();
    if suit.markers.len() == model_markers.len() && namesakes.iter().all(Option::is_some) {
        return namesakes;
    }
    let named: Vec<Option<usize>> = model_markers
        .iter()
        .map(|name| {
            let stands =
                suit.markers.iter().position(|m| m.stands_for.as_deref().is_some_and(|s| s.eq_ignore_ascii_case(name)));
            // A marker named like a model input fills it unless it says it stands for another.
            stands.or_else(|| {
                suit.markers.iter().position(|m| {
                    m.is_called(name) && m.stands_for.as_deref().is_none_or(|s| s.eq_ignore_ascii_case(name))
                })
            })
        })
        .collect();
    stand_ins(suit, model_markers, named)
}

/// Fills each input of `inputs` (per model marker, the suit marker filling it) that is
/// still empty with the suit's nearest placed marker on the model marker's segment, within
/// [`STAND_IN_REACH`] of the model marker's place in `cmu41` (the shipped models' suit; a
/// model marker it lacks gets none). A marker that names a model input, or stands for one,
/// stands in for no other; the nearest pairs are taken first.
fn stand_ins(suit: &MarkerSet, model_markers: &[String], mut inputs: Vec<Option<usize>>) -> Vec<Option<usize>> {
    let model_suit = MarkerSet::cmu41();
    let free = |marker: &Marker| {
        marker.placed && marker.stands_for.is_none() && !model_markers.iter().any(|name| marker.is_called(name))
    };
    let mut pairs: Vec<(f32, usize, usize)> = Vec::new();
    for (input, name) in model_markers.iter().enumerate().filter(|(i, _)| inputs[*i].is_none()) {
        let Some(home) = model_suit.markers.iter().find(|m| m.name == *name).and_then(|m| m.influences.first()) else {
            continue;
        };
        for (k, marker) in suit.markers.iter().enumerate().filter(|(k, m)| free(m) && !inputs.contains(&Some(*k))) {
            if let Some(on_segment) = marker.influences.iter().find(|i| i.joint == home.joint) {
                let distance = on_segment.offset.distance(home.offset);
                if distance <= STAND_IN_REACH {
                    pairs.push((distance, input, k));
                }
            }
        }
    }
    pairs.sort_by(|a, b| a.0.total_cmp(&b.0));
    for (_, input, k) in pairs {
        if inputs[input].is_none() && !inputs.contains(&Some(k)) {
            inputs[input] = Some(k);
        }
    }
    inputs
}

/// Whether `marker` is named like the model marker `name` or says it stands for it.
fn names_input(marker: &Marker, name: &str) -> bool {
    marker.is_called(name) || marker.stands_for.as_deref().is_some_and(|s| s.eq_ignore_ascii_case(name))
}

/// The suit of `suits` whose markers the capture's labels name most (on a tie, the one
/// the capture fills the larger share of).
///
/// # Errors
/// If no suit fills enough of the model's inputs ([`MIN_INPUT_SHARE`], [`MIN_REFERENCES`]
/// of its reference markers): the error names the closest suits and how to describe one's own.
pub fn choose_suit(
    suits: &[MarkerSet],
    model_markers: &[String],
    references: &[usize],
    take: &MarkerTake,
) -> Result<SuitMatch, ModelError> {
    let mut matches: Vec<SuitMatch> = suits.iter().map(|s| match_suit(s, model_markers, take, false)).collect();
    let share = |m: &SuitMatch| m.matched_count() as f32 / m.suit.markers.len().max(1) as f32;
    matches.sort_by(|a, b| b.matched_count().cmp(&a.matched_count()).then(share(b).total_cmp(&share(a))));
    let ranking: Vec<(String, usize)> = matches.iter().map(|m| (m.suit.name.clone(), m.matched_count())).collect();
    let mut best =
        matches.into_iter().next().ok_or_else(|| ModelError::Incompatible("no suits to choose from".into()))?;
    best.ranking = ranking;
    check_inputs(&best, model_markers, references, take)?;
    Ok(best)
}

/// Whether a suit's match fills enough of the model to solve.
///
/// # Errors
/// If it fills too few inputs or reference markers.
pub fn check_inputs(
    found: &SuitMatch,
    model_markers: &[String],
    references: &[usize],
    take: &MarkerTake,
) -> Result<(), ModelError> {
    let filled = |m: usize| found.inputs[m].is_some_and(|k| found.columns[k].is_some());
    let references_filled = references.iter().filter(|&&r| filled(r)).count();
    let inputs = found.filled_inputs();
    if (inputs as f32) >= MIN_INPUT_SHARE * model_markers.len() as f32
        && references_filled >= MIN_REFERENCES.min(references.len())
    {
        return Ok(());
    }
    let how = "Describe the suit in a JSON file (each label's segment, optionally its place and the model marker \
               it stands for) and pass it with --markerset FILE";
    if found.matched_count() == 0 && found.forced {
        return Err(ModelError::Incompatible(format!(
            "suit {} names none of the capture's labels. {how}. The capture's labels are: {}",
            found.suit.name,
            take.labels.join(" ")
        )));
    }
    if found.matched_count() == 0 {
        let suits: Vec<&str> = found.ranking.iter().map(|(name, _)| name.as_str()).collect();
        return Err(ModelError::Incompatible(format!(
            "no shipped suit names any of the capture's labels ({}). {how}. The capture's labels are: {}",
            if suits.is_empty() { found.suit.name.clone() } else { suits.join(", ") },
            take.labels.join(" ")
        )));
    }
    let closest: Vec<String> = found.ranking.iter().take(3).map(|(name, n)| format!("{name} ({n} markers)")).collect();
    let references: Vec<&str> = references.iter().map(|&r| model_markers[r].as_str()).collect();
    Err(ModelError::Incompatible(format!(
        "the capture's suit fills too little of the model to solve: {} fills {inputs} of the model's {} inputs and \
         {references_filled} of its reference markers ({}), needing a third of the inputs and {MIN_REFERENCES} \
         references{}. {how}, each marker that sits where a model marker does standing for it. The capture's labels \
         are: {}",
        found.suit.name,
        model_markers.len(),
        references.join(" "),
        if closest.is_empty() { String::new() } else { format!("; the closest suits: {}", closest.join(", ")) },
        take.labels.join(" ")
    )))
}

/// Of the columns whose label `is_marker` accepts (with its `Subject:` prefix dropped, else
/// also a `Prefix_` one), the one with the most positions.
fn best_column(take: &MarkerTake, is_marker: impl Fn(&str) -> bool) -> Option<usize> {
    let accepts = |label: &str| {
        let bare = split_subject(label).1.trim();
        is_marker(bare) || bare.split_once('_').is_some_and(|(_, rest)| is_marker(rest))
    };
    let n = take.labels.len();
    let seen = |c: usize| (0..take.frames).filter(|&f| take.valid[f * n + c]).count();
    (0..n).filter(|&c| accepts(&take.labels[c])).max_by_key(|&c| (seen(c), std::cmp::Reverse(c)))
}

#[cfg(test)]
mod tests {
    use super::*;
    use mocap_synth::rig::Rig;

    /// A suit on body24 from the markers' JSON.
    fn suit(markers: &str) -> MarkerSet {
        let json = format!(r#"{{"name": "s", "rig": "body24", "markers": [{markers}]}}"#);
        MarkerSet::from_json(&json, &Rig::body24()).unwrap()
    }

    fn names(names: &[&str]) -> Vec<String> {
        names.iter().map(|s| s.to_string()).collect()
    }

    fn take(labels: &[&str]) -> MarkerTake {
        let mut t = MarkerTake::new(100.0, labels.iter().map(|s| s.to_string()).collect(), 2);
        t.valid.iter_mut().for_each(|v| *v = true);
        t
    }

    #[test]
    fn labels_match_by_name_alias_and_prefix() {
        let suit = suit(
            r#"
            {"name": "LASI", "stands_for": "LFWT", "segment": "pelvis"},
            {"name": "RBAK", "aliases": ["RBAC"], "segment": "spine3"},
            {"name": "LFWT", "stands_for": "LBWT", "segment": "pelvis"}"#,
        );
        let model = names(&["LFWT", "RBAC", "LBWT", "STRN"]);
        let t = take(&["Sub:lasi", "Skeleton_RBAC", "LFWT", "X"]);
        let m = match_suit(&suit, &model, &t, true);
        assert_eq!(m.columns, vec![Some(0), Some(1), Some(2)]);
        // LFWT fills LBWT (it says so), not the model's LFWT: LASI does.
        assert_eq!(m.inputs, vec![Some(0), Some(1), Some(2), None]);
        assert_eq!(match_suit_names(&suit, &model), m.inputs);
        assert_eq!(m.filled_inputs(), 3);
        assert_eq!(m.ignored(&t.labels), names(&["X"]));
    }

    #[test]
    fn an_empty_input_takes_the_nearest_marker_on_its_segment() {
        // cmu41's LWRA sits at (0.263, -0.102, 0.034) from the left elbow, RBAC at (-0.135,
        // 0.072, 0.216) from spine3.
        let suit = suit(
            r#"
            {"name": "FAR", "part": "wrist", "influences": [{"joint": "left_elbow", "weight": 1, "offset": [0.263, 0.02, 0.034]}]},
            {"name": "NEAR", "part": "wrist", "influences": [{"joint": "left_elbow", "weight": 1, "offset": [0.263, -0.02, 0.034]}]},
            {"name": "BACK", "part": "torso", "influences": [{"joint": "spine3", "weight": 1, "offset": [0.1, 0.072, 0.216]}]},
            {"name": "SAID", "stands_for": "LFWT", "part": "wrist", "influences": [{"joint": "left_elbow", "weight": 1, "offset": [0.263, -0.1, 0.034]}]},
            {"name": "UNPLACED", "segment": "left_elbow"}"#,
        );
        let model = names(&["LWRA", "RBAC", "LFWT", "LFRM"]);
        // NEAR, 82 mm from LWRA, fills it; FAR, 105 mm from LFRM (cmu41's forearm marker,
        // on the same segment) and 122 from LWRA, fills LFRM; BACK is 235 mm from RBAC;
        // SAID stands for LFWT only, though it sits 2 mm from LWRA; UNPLACED has no place
        // to be near.
        assert_eq!(match_suit_names(&suit, &model), vec![Some(1), None, Some(3), Some(0)]);
    }

    #[test]
    fn a_models_own_suit_fills_each_input_with_its_namesake() {
        // Trained on this suit, the model has an input LWRB of its own: LWRB fills it,
        // though the suit says LWRB stands for cmu41's LWRA.
        let suit = suit(
            r#"
            {"name": "LWRB", "stands_for": "LWRA", "segment": "left_wrist"},
            {"name": "LWRA", "segment": "left_wrist"}"#,
        );
        let own = names(&["LWRA", "LWRB"]);
        assert_eq!(match_suit_names(&suit, &own), vec![Some(1), Some(0)]);
        let other = names(&["LWRA", "LWRB", "LFIN"]);
        assert_eq!(match_suit_names(&suit, &other), vec![Some(0), None, None]);
    }

    #[test]
    fn a_repeated_label_takes_its_fuller_column() {
        let suit = suit(r#"{"name": "RKNE", "segment": "right_hip"}"#);
        let mut t = take(&["RKNE", "RKNE"]);
        t.valid[0] = false;
        let m = match_suit(&suit, &[], &t, true);
        assert_eq!(m.columns, vec![Some(1)]);
    }
}
