//! Rendering of command results, as JSON or for people.

use mocap_formats::{Contents, Format};
use serde::Serialize;
use std::fmt::Write;

/// What `mocap info` reports. Field names are a stable interface (scripts read them).
#[derive(Serialize)]
pub struct Summary {
    format: &'static str,
    #[serde(skip_serializing_if = "Option::is_none")]
    storage: Option<String>,
    frame_rate: f64,
    frame_count: usize,
    first_frame: u32,
    duration_s: f64,
    /// Units as the file declares them (`null` when it declares none).
    units: Option<String>,
    /// The unit and up axis the data was read as.
    read_as: ReadAs,
    markers: Vec<String>,
    #[serde(skip_serializing_if = "Option::is_none")]
    valid_ratio: Option<f64>,
    analog_channels: Vec<String>,
    #[serde(skip_serializing_if = "Option::is_none")]
    analog_rate: Option<f64>,
    events: Vec<EventSummary>,
    #[serde(skip_serializing_if = "Option::is_none")]
    joints: Option<Vec<String>>,
    #[serde(skip_serializing_if = "Option::is_none")]
    parameter_groups: Option<Vec<String>>,
    warnings: usize,
    /// Every parameter as `GROUP:NAME` and its values, with `--parameters`.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub parameters: Option<Vec<(String, serde_json::Value)>>,
}

/// Every parameter as `GROUP:NAME` with its values (text as strings).
pub fn parameter_listing(ps: &mocap_core::Parameters) -> Vec<(String, serde_json::Value)> {
    use mocap_core::ParamData;
    use serde_json::json;
    ps.groups
        .iter()
        .flat_map(|g| {
            g.parameters.iter().map(move |p| {
                let values = match &p.data {
                    ParamData::Char(_) => json!(p.strings()),
                    ParamData::Byte(v) => json!(v),
                    ParamData::Int(v) => json!(v),
                    // Shortest decimals: 65.053, not 65.05300140380859.
                    ParamData::Float(v) => {
                        json!(v.iter().map(|x| x.to_string().parse::<f64>().unwrap_or(0.0)).collect::<Vec<_>>())
                    }
                };
                (format!("{}:{}", g.name, p.name), values)
            })
        })
        .collect()
}

#[derive(Serialize)]
struct ReadAs {
    unit: String,
    up: String,
}

#[derive(Serialize)]
struct EventSummary {
    label: String,
    context: String,
    time: f64,
}

impl Summary {
    pub fn new(format: Format, contents: &Contents) -> Summary {
        match contents {
            Contents::Markers(m) => {
                let t = &m.take;
                Summary {
                    format: format.name(),
                    storage: m.storage.clone(),
                    frame_rate: t.frame_rate,
                    frame_count: t.frame_count(),
                    first_frame: t.first_frame,
                    duration_s: t.duration(),
                    units: m.declared_units.clone(),
                    read_as: ReadAs { unit: t.source.unit.to_string(), up: t.source.up.to_string() },
                    markers: t.labels.clone(),
                    valid_ratio: Some(round(t.valid_ratio(), 6)),
                    analog_channels: t.analog.channels.iter().map(|c| c.label.clone()).collect(),
                    analog_rate: (!t.analog.channels.is_empty()).then_some(t.analog.rate),
                    events: t
                        .events
                        .iter()
                        .map(|e| EventSummary {
                            label: e.label.clone(),
                            context: e.context.clone(),
                            time: round(e.time, 6),
                        })
                        .collect(),
                    joints: None,
                    parameter_groups: (!t.parameters.groups.is_empty())
                        .then(|| t.parameters.groups.iter().map(|g| g.name.clone()).collect()),
                    warnings: m.warnings.0.len(),
                    parameters: None,
                }
            }
            Contents::Skeletal(s) => Summary {
                format: format.name(),
                storage: None,
                frame_rate: s.motion.frame_rate,
                frame_count: s.motion.frame_count(),
                first_frame: 1,
                duration_s: if s.motion.frame_rate > 0.0 {
                    s.motion.frame_count() as f64 / s.motion.frame_rate
                } else {
                    0.0
                },
                units: None,
                read_as: ReadAs { unit: s.source.unit.to_string(), up: s.source.up.to_string() },
                markers: s.markers.as_ref().map(|m| m.labels.clone()).unwrap_or_default(),
                valid_ratio: s.markers.as_ref().map(|m| round(m.valid_ratio(), 6)),
                analog_channels: Vec::new(),
                analog_rate: None,
                events: Vec::new(),
                joints: Some(s.skeleton.joints.iter().map(|j| j.name.clone()).collect()),
                parameter_groups: None,
                warnings: s.warnings.0.len(),
                parameters: None,
            },
        }
    }

    /// A short summary for people.
    pub fn human(&self) -> String {
        let mut s = String::new();
        let _ = writeln!(
            s,
            "format       {}{}",
            self.format,
            self.storage.as_ref().map(|x| format!(" ({x})")).unwrap_or_default()
        );
        let _ = writeln!(
            s,
            "frames       {} at {} Hz, first {} ({:.3} s)",
            self.frame_count, self.frame_rate, self.first_frame, self.duration_s
        );
        let _ = writeln!(
            s,
            "units        {} (read as {}, {} up)",
            self.units.as_deref().unwrap_or("not declared"),
            self.read_as.unit,
            self.read_as.up
        );
        if !self.markers.is_empty() || self.joints.is_none() {
            let _ = writeln!(
                s,
                "markers      {}{}: {}",
                self.markers.len(),
                self.valid_ratio.map(|v| format!(" ({:.1}% of positions valid)", v * 100.0)).unwrap_or_default(),
                list(&self.markers)
            );
        }
        if !self.analog_channels.is_empty() {
            let _ = writeln!(
                s,
                "analog       {} at {} Hz: {}",
                self.analog_channels.len(),
                self.analog_rate.unwrap_or(0.0),
                list(&self.analog_channels)
            );
        }
        if !self.events.is_empty() {
            let events: Vec<String> = self
                .events
                .iter()
                .map(|e| format!("{} {} @ {:.3}s", e.context, e.label, e.time).trim().to_string())
                .collect();
            let _ = writeln!(s, "events       {}: {}", self.events.len(), list(&events));
        }
        if let Some(joints) = &self.joints {
            let _ = writeln!(s, "joints       {}: {}", joints.len(), list(joints));
        }
        if let Some(groups) = &self.parameter_groups {
            let _ = writeln!(s, "groups       {}", groups.join(" "));
        }
        for (name, values) in self.parameters.iter().flatten() {
            let mut v = values.to_string();
            if v.len() > 200 {
                let cut = (0..=200).rev().find(|&i| v.is_char_boundary(i)).unwrap_or(0);
                v.truncate(cut);
                v.push_str(" ...");
            }
            let _ = writeln!(s, "  {name} = {v}");
        }
        s
    }
}

fn list(items: &[String]) -> String {
    const SHOWN: usize = 12;
    let mut s = items.iter().take(SHOWN).cloned().collect::<Vec<_>>().join(" ");
    if items.len() > SHOWN {
        let _ = write!(s, " ... (+{})", items.len() - SHOWN);
    }
    s
}

fn round(x: f64, digits: i32) -> f64 {
    let f = 10f64.powi(digits);
    (x * f).round() / f
}
