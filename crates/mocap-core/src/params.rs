//! Raw parameter groups, as C3D files store them (`POINT:LABELS`, `ANALOG:SCALE`,
//! `FORCE_PLATFORM:CORNERS`...). The convenient fields of [`crate::MarkerTake`] are read
//! from these; the groups themselves are kept whole so that a file read and written again
//! keeps every group and parameter it had, including ones this toolkit does not know.

/// Every parameter group of a file, in file order.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Parameters {
    /// The groups, in the order the file listed them.
    pub groups: Vec<ParameterGroup>,
}

/// A named group of parameters.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct ParameterGroup {
    /// Group number in the file (1..=127).
    pub id: u8,
    /// Upper-case group name (`POINT`).
    pub name: String,
    /// Free description.
    pub description: String,
    /// Whether the file marked the group locked (read-only for editors).
    pub locked: bool,
    /// The group's parameters, in file order.
    pub parameters: Vec<Parameter>,
}

/// One parameter: a typed array with up to seven dimensions.
#[derive(Clone, Debug, PartialEq)]
pub struct Parameter {
    /// Upper-case parameter name (`LABELS`).
    pub name: String,
    /// Free description.
    pub description: String,
    /// Whether the file marked the parameter locked.
    pub locked: bool,
    /// Dimensions, first varying fastest (for text, the first is the string length).
    /// Empty for a scalar.
    pub dimensions: Vec<u16>,
    /// The values, in storage order.
    pub data: ParamData,
}

/// The values of a parameter, already converted to this machine's number formats.
#[derive(Clone, Debug, PartialEq)]
pub enum ParamData {
    /// Characters (C3D type -1), usually fixed-width, space-padded strings.
    Char(Vec<u8>),
    /// Bytes (C3D type 1).
    Byte(Vec<u8>),
    /// 16-bit integers (C3D type 2); many files mean them as unsigned.
    Int(Vec<i16>),
    /// 32-bit floats (C3D type 4).
    Float(Vec<f32>),
}

impl Parameters {
    /// The group with this name (case-insensitive).
    pub fn group(&self, name: &str) -> Option<&ParameterGroup> {
        self.groups.iter().find(|g| g.name.eq_ignore_ascii_case(name))
    }

    /// The group with this name, mutable.
    pub fn group_mut(&mut self, name: &str) -> Option<&mut ParameterGroup> {
        self.groups.iter_mut().find(|g| g.name.eq_ignore_ascii_case(name))
    }

    /// The parameter `group:name` (case-insensitive).
    pub fn get(&self, group: &str, name: &str) -> Option<&Parameter> {
        self.group(group)?.parameters.iter().find(|p| p.name.eq_ignore_ascii_case(name))
    }

    /// Sets `group:name`, creating the group and parameter when absent and keeping
    /// the parameter's description and position when present.
    pub fn set(&mut self, group: &str, name: &str, dimensions: Vec<u16>, data: ParamData) {
        if self.group(group).is_none() {
            let id = (1..=127u8).find(|id| self.groups.iter().all(|g| g.id != *id)).unwrap_or(127);
            self.groups.push(ParameterGroup { id, name: group.to_ascii_uppercase(), ..ParameterGroup::default() });
        }
        let g = self.group_mut(group).expect("group was just ensured");
        match g.parameters.iter_mut().find(|p| p.name.eq_ignore_ascii_case(name)) {
            Some(p) => {
                p.dimensions = dimensions;
                p.data = data;
            }
            None => g.parameters.push(Parameter {
                name: name.to_ascii_uppercase(),
                description: String::new(),
                locked: false,
                dimensions,
                data,
            }),
        }
    }

    /// Removes `group:name` if present.
    pub fn remove(&mut self, group: &str, name: &str) {
        if let Some(g) = self.group_mut(group) {
            g.parameters.retain(|p| !p.name.eq_ignore_ascii_case(name));
        }
    }
}

impl Parameter {
    /// Number of stored values (the product of the dimensions; 1 for a scalar).
    pub fn len(&self) -> usize {
        match &self.data {
            ParamData::Char(v) | ParamData::Byte(v) => v.len(),
            ParamData::Int(v) => v.len(),
            ParamData::Float(v) => v.len(),
        }
    }

    /// Whether the parameter holds no values.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// The values as floats, whatever their stored type (text gives nothing).
    pub fn floats(&self) -> Vec<f32> {
        match &self.data {
            ParamData::Char(_) => Vec::new(),
            ParamData::Byte(v) => v.iter().map(|&b| b as f32).collect(),
            ParamData::Int(v) => v.iter().map(|&i| i as f32).collect(),
            ParamData::Float(v) => v.clone(),
        }
    }

    /// The first value as a float.
    pub fn float(&self) -> Option<f32> {
        match &self.data {
            ParamData::Char(_) => None,
            ParamData::Byte(v) => v.first().map(|&b| b as f32),
            ParamData::Int(v) => v.first().map(|&i| i as f32),
            ParamData::Float(v) => v.first().copied(),
        }
    }

    /// The first value as an unsigned 16-bit count: C3D counts (`POINT:USED`,
    /// `POINT:FRAMES`) are stored as signed 16-bit words but mean 0..=65535.
    pub fn count(&self) -> Option<u32> {
        match &self.data {
            ParamData::Int(v) => v.first().map(|&i| i as u16 as u32),
            ParamData::Float(v) => v.first().filter(|f| f.is_finite() && **f >= 0.0).map(|&f| f.round() as u32),
            ParamData::Byte(v) => v.first().map(|&b| b as u32),
            ParamData::Char(_) => None,
        }
    }

    /// The values as trimmed strings: text parameters split by their first dimension.
    pub fn strings(&self) -> Vec<String> {
        let ParamData::Char(bytes) = &self.data else { return Vec::new() };
        let width = match self.dimensions.first() {
            Some(&w) if w > 0 && self.dimensions.len() > 1 => w as usize,
            _ => bytes.len().max(1),
        };
        bytes
            .chunks(width)
            .map(|c| {
                // Text may be Latin-1; map bytes one to one rather than failing.
                let s: String = c.iter().map(|&b| if b == 0 { ' ' } else { b as char }).collect();
                s.trim().to_string()
            })
            .collect()
    }
}

impl ParamData {
    /// Packs strings into a fixed-width text array, returning the dimensions
    /// `[width, count]` and the data (width at least 1 so readers see a real array).
    pub fn from_strings<S: AsRef<str>>(strings: &[S]) -> (Vec<u16>, ParamData) {
        let width = strings.iter().map(|s| latin1(s.as_ref()).len()).max().unwrap_or(0).max(1);
        let mut bytes = Vec::with_capacity(width * strings.len());
        for s in strings {
            let mut b = latin1(s.as_ref());
            b.resize(width, b' ');
            bytes.extend_from_slice(&b);
        }
        (vec![width as u16, strings.len() as u16], ParamData::Char(bytes))
    }
}

/// Text as one byte per character (C3D text is 8-bit); characters beyond Latin-1 become `?`.
fn latin1(s: &str) -> Vec<u8> {
    s.chars().map(|c| if (c as u32) < 256 { c as u32 as u8 } else { b'?' }).collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn strings_round_trip_through_fixed_width_text() {
        let (dims, data) = ParamData::from_strings(&["LFWT", "Male:RFWT", "é"]);
        let p = Parameter { name: "LABELS".into(), description: String::new(), locked: false, dimensions: dims, data };
        assert_eq!(p.strings(), vec!["LFWT", "Male:RFWT", "é"]);
    }

    #[test]
    fn set_creates_and_replaces() {
        let mut ps = Parameters::default();
        ps.set("point", "used", vec![], ParamData::Int(vec![-3]));
        assert_eq!(ps.get("POINT", "USED").unwrap().count(), Some(65533));
        ps.set("POINT", "USED", vec![], ParamData::Int(vec![4]));
        assert_eq!(ps.groups.len(), 1);
        assert_eq!(ps.get("POINT", "USED").unwrap().count(), Some(4));
    }
}
