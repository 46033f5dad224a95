//! The C3D parameter section: groups and typed parameters, parsed into
//! [`mocap_core::Parameters`] and written back.

use super::header::{BLOCK, MAGIC};
use super::processor::Processor;
use crate::{Error, Format, Warnings};
use mocap_core::{ParamData, Parameter, ParameterGroup, Parameters};

/// Parses the parameter section that starts at byte `start`.
///
/// The walk follows each entry's offset to the next one, bounded by the file's length
/// (not by the block count in the section header: some writers let parameters run past
/// it). A broken entry ends the walk with a warning; what was read before it is kept.
pub fn parse(bytes: &[u8], start: usize, p: Processor, warnings: &mut Warnings) -> Result<Parameters, Error> {
    let declared_end = start + BLOCK * bytes[start + 2].max(1) as usize;
    let mut groups: Vec<ParameterGroup> = Vec::new();
    // Parameters may precede their group's entry: collect them by group id first.
    let mut orphans: Vec<(u8, Parameter)> = Vec::new();
    let mut junk_groups: Vec<u8> = Vec::new();
    let mut pos = start + 4;
    let mut overflow_warned = false;
    loop {
        let Some(&[len, id]) = bytes.get(pos..pos + 2).map(|s| <&[u8; 2]>::try_from(s).unwrap()) else {
            warnings.push(pos as u64, "parameter section ends without a terminating entry");
            break;
        };
        let (len, id) = (len as i8, id as i8);
        if len == 0 || id == 0 {
            break;
        }
        let name_len = len.unsigned_abs() as usize;
        let entry = pos;
        let Some(name) = bytes.get(pos + 2..pos + 2 + name_len) else {
            warnings.push(entry as u64, "parameter entry runs past the end of the file");
            break;
        };
        let name = text(name);
        let offset_at = pos + 2 + name_len;
        let Some(offset) = bytes.get(offset_at..offset_at + 2).map(|b| p.i16(b)) else {
            warnings.push(entry as u64, "parameter entry runs past the end of the file");
            break;
        };
        let body = offset_at + 2;
        let next = if offset == 0 { None } else { Some(offset_at as i64 + offset as i64) };
        let parsed = if id < 0 {
            parse_group_body(bytes, body).map(|description| {
                let gid = id.unsigned_abs();
                if let Some(g) = groups.iter_mut().find(|g| g.id == gid) {
                    warnings.push(entry as u64, format!("group {gid} (`{name}`) is defined twice; keeping the first"));
                    let _ = g;
                } else {
                    groups.push(ParameterGroup {
                        id: gid,
                        name: name.to_ascii_uppercase(),
                        description,
                        locked: len < 0,
                        parameters: Vec::new(),
                    });
                }
            })
        } else {
            parse_parameter_body(bytes, body, p).map(|(dimensions, data, description)| {
                orphans.push((
                    id as u8,
                    Parameter { name: name.to_ascii_uppercase(), description, locked: len < 0, dimensions, data },
                ))
            })
        };
        if let Ok(()) = parsed
            && !is_name(&name)
        {
            // Corrupt sections yield "names" of control bytes; writing them back would make
            // the file unreadable elsewhere (ezc3d), and nothing can look them up anyway.
            warnings.push(entry as u64, format!("ignoring an entry with the unprintable name {name:?}"));
            if id < 0 {
                junk_groups.push(id.unsigned_abs());
                groups.retain(|g| g.id != id.unsigned_abs() || g.name != name.to_ascii_uppercase());
            } else {
                orphans.pop();
            }
        }
        if let Err(reason) = parsed {
            warnings.push(
                entry as u64,
                format!("parameter entry `{name}` is broken ({reason}); ignoring it and what follows"),
            );
            break;
        }
        if !overflow_warned && body > declared_end {
            overflow_warned = true;
            warnings.push(
                entry as u64,
                "parameters run past the block count declared in the parameter section; reading on",
            );
        }
        match next {
            None => break,
            Some(n) if n <= pos as i64 || n as usize >= bytes.len() => {
                if n <= pos as i64 {
                    warnings.push(
                        offset_at as u64,
                        format!("entry `{name}` points backwards (offset {offset}); stopping here"),
                    );
                }
                break;
            }
            Some(n) => pos = n as usize,
        }
    }
    for (gid, param) in orphans {
        if junk_groups.contains(&gid) && groups.iter().all(|g| g.id != gid) {
            continue; // its group was junk
        }
        match groups.iter_mut().find(|g| g.id == gid) {
            Some(g) => {
                if g.parameters.iter().any(|q| q.name == param.name) {
                    warnings
                        .push(None, format!("parameter {}:{} is defined twice; keeping the first", g.name, param.name));
                } else {
                    g.parameters.push(param);
                }
            }
            None => {
                warnings.push(
                    None,
                    format!(
                        "parameter `{}` belongs to group {gid}, which is not defined; kept under GROUP{gid}",
                        param.name
                    ),
                );
                groups.push(ParameterGroup {
                    id: gid,
                    name: format!("GROUP{gid}"),
                    description: String::new(),
                    locked: false,
                    parameters: vec![param],
                });
            }
        }
    }
    if groups.is_empty() {
        return Err(Error::parse(Format::C3d, (start + 4) as u64, "the parameter section holds no groups"));
    }
    Ok(Parameters { groups })
}

/// Whether a group or parameter name is printable ASCII. The standard says letters,
/// digits and underscores; real writers add spaces (Qualisys: `Uncropped Measurement
/// Length`), never control bytes.
fn is_name(name: &str) -> bool {
    name.bytes().any(|b| b.is_ascii_graphic()) && name.bytes().all(|b| b.is_ascii_graphic() || b == b' ')
}

fn parse_group_body(bytes: &[u8], body: usize) -> Result<String, &'static str> {
    // A group may end right at the end of the file with no description byte.
    let Some(&n) = bytes.get(body) else { return Ok(String::new()) };
    Ok(bytes.get(body + 1..body + 1 + n as usize).map(text).unwrap_or_default())
}

fn parse_parameter_body(
    bytes: &[u8],
    body: usize,
    p: Processor,
) -> Result<(Vec<u16>, ParamData, String), &'static str> {
    let &kind = bytes.get(body).ok_or("no data type")?;
    let &ndims = bytes.get(body + 1).ok_or("no dimension count")?;
    if ndims > 7 {
        return Err("more than 7 dimensions");
    }
    let dims_at = body + 2;
    let dims = bytes.get(dims_at..dims_at + ndims as usize).ok_or("dimensions run past the end of the file")?;
    let dimensions: Vec<u16> = dims.iter().map(|&d| d as u16).collect();
    let count: usize = dims.iter().map(|&d| d as usize).product();
    let data_at = dims_at + ndims as usize;
    let size = match kind as i8 {
        -1 | 1 => 1,
        2 => 2,
        4 => 4,
        _ => return Err("unknown data type"),
    };
    let raw = bytes.get(data_at..data_at + count * size).ok_or("data runs past the end of the file")?;
    let data = match kind as i8 {
        -1 => ParamData::Char(raw.to_vec()),
        1 => ParamData::Byte(raw.to_vec()),
        2 => ParamData::Int(raw.chunks_exact(2).map(|b| p.i16(b)).collect()),
        _ => ParamData::Float(raw.chunks_exact(4).map(|b| p.f32(b)).collect()),
    };
    let desc_at = data_at + count * size;
    let description = match bytes.get(desc_at) {
        Some(&n) => bytes.get(desc_at + 1..desc_at + 1 + n as usize).map(text).unwrap_or_default(),
        None => String::new(),
    };
    Ok((dimensions, data, description))
}

/// Text as one byte per character: C3D text is 8-bit (often Latin-1), never UTF-8 by rule.
fn text(b: &[u8]) -> String {
    b.iter().map(|&c| if c == 0 { ' ' } else { c as char }).collect::<String>().trim_end().to_string()
}

fn latin1(s: &str) -> Vec<u8> {
    s.chars().map(|c| if (c as u32) < 256 { c as u32 as u8 } else { b'?' }).collect()
}

/// Serialises parameters as an Intel parameter section (header bytes included), padded
/// to whole blocks. Fails when a value does not fit the format (names over 127
/// characters, dimensions over 255).
pub fn write(params: &Parameters) -> Result<Vec<u8>, Error> {
    let limit = |reason: String| Error::Limit { format: Format::C3d, reason };
    let mut out = vec![0x01, MAGIC, 0, 84];
    for g in &params.groups {
        let name = checked_name(&g.name).map_err(limit)?;
        let desc = truncated(&g.description);
        out.push(signed_len(name.len(), g.locked));
        out.push((-(g.id as i8)) as u8);
        out.extend_from_slice(&name);
        out.extend_from_slice(&(3 + desc.len() as i16).to_le_bytes());
        out.push(desc.len() as u8);
        out.extend_from_slice(&desc);
    }
    for g in &params.groups {
        for prm in &g.parameters {
            let name = checked_name(&prm.name).map_err(|r| limit(format!("{}:{r}", g.name)))?;
            let desc = truncated(&prm.description);
            if prm.dimensions.len() > 7 || prm.dimensions.iter().any(|&d| d > 255) {
                return Err(limit(format!(
                    "{}:{} has dimensions {:?} (at most 7, each at most 255)",
                    g.name, prm.name, prm.dimensions
                )));
            }
            let (kind, data): (i8, Vec<u8>) = match &prm.data {
                ParamData::Char(v) => (-1, v.clone()),
                ParamData::Byte(v) => (1, v.clone()),
                ParamData::Int(v) => (2, v.iter().flat_map(|x| x.to_le_bytes()).collect()),
                ParamData::Float(v) => (4, v.iter().flat_map(|x| x.to_le_bytes()).collect()),
            };
            let expected: usize = prm.dimensions.iter().map(|&d| d as usize).product();
            if expected != prm.len() {
                return Err(limit(format!(
                    "{}:{} holds {} values but its dimensions {:?} say {expected}",
                    g.name,
                    prm.name,
                    prm.len(),
                    prm.dimensions
                )));
            }
            out.push(signed_len(name.len(), prm.locked));
            out.push(g.id);
            out.extend_from_slice(&name);
            let offset = 2 + 1 + 1 + prm.dimensions.len() + data.len() + 1 + desc.len();
            let offset =
                i16::try_from(offset).map_err(|_| limit(format!("{}:{} is larger than 32 KB", g.name, prm.name)))?;
            out.extend_from_slice(&offset.to_le_bytes());
            out.push(kind as u8);
            out.push(prm.dimensions.len() as u8);
            out.extend(prm.dimensions.iter().map(|&d| d as u8));
            out.extend_from_slice(&data);
            out.push(desc.len() as u8);
            out.extend_from_slice(&desc);
        }
    }
    // A zero name length ends the section; pad to whole blocks.
    out.extend_from_slice(&[0, 0]);
    let blocks = out.len().div_ceil(BLOCK);
    if blocks > 255 {
        return Err(limit(format!("parameter section needs {blocks} blocks (at most 255)")));
    }
    out.resize(blocks * BLOCK, 0);
    out[2] = blocks as u8;
    Ok(out)
}

fn checked_name(name: &str) -> Result<Vec<u8>, String> {
    let b = latin1(&name.to_ascii_uppercase());
    if b.is_empty() || b.len() > 127 {
        return Err(format!("name `{name}` must have 1 to 127 characters"));
    }
    Ok(b)
}

/// Descriptions longer than 127 bytes are cut: the length byte is unsigned by the
/// standard, but ezc3d reads it signed and rejects the file.
fn truncated(description: &str) -> Vec<u8> {
    let mut b = latin1(description);
    b.truncate(127);
    // The reader trims trailing blanks: trim here too, so a rewrite is byte-identical.
    while b.last().is_some_and(|c| c.is_ascii_whitespace() || *c == 0) {
        b.pop();
    }
    b
}

fn signed_len(len: usize, locked: bool) -> u8 {
    if locked { (-(len as i8)) as u8 } else { len as u8 }
}
