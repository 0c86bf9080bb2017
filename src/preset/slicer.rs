//! 3D Slicer's volume-property formats: `presets.xml` (every
//! `VolumeProperty` element), the legacy line-per-field `.vp`, and `.vp.json`.
//!
//! Number lists are "N v1 … vN": scalar opacity and gradient opacity as
//! (x, α) pairs, colour as (x, r, g, b) quadruples.

use super::PresetError;
use super::model::{Preset, PresetModality, ShadingSpec, TransferSpec};
use crate::frame::Mode;
use std::path::Path;

/// Slicer's modality from its preset naming (CT-…, MR-…, US-…, uCT-…).
fn modality(name: &str) -> PresetModality {
    let angio = ["AAA", "Angio", "Arter", "Vessel", "Vascul", "Cardiac", "Contrast"];
    if name.starts_with("uCT") {
        PresetModality::MicroCt
    } else if name.starts_with("CT") {
        if angio.iter().any(|a| name.contains(a)) { PresetModality::Cta } else { PresetModality::Ct }
    } else if name.starts_with("MR") {
        PresetModality::Mr
    } else if name.starts_with("US") {
        PresetModality::Us
    } else {
        PresetModality::Other
    }
}

/// "N v1 … vN" as groups of `group` numbers.
fn number_list(path: &Path, preset: &str, field: &str, text: &str, group: usize) -> Result<Vec<Vec<f64>>, PresetError> {
    let err = |reason: String| PresetError::invalid(path, Some(preset), Some(field), reason);
    let mut numbers = text.split_whitespace();
    let count: usize = numbers
        .next()
        .ok_or_else(|| err("empty".into()))?
        .parse::<f64>()
        .ok()
        .filter(|n| n.fract() == 0.0 && *n >= 0.0)
        .map(|n| n as usize)
        .ok_or_else(|| err("does not start with a count".into()))?;
    let values: Vec<f64> = numbers
        .map(|t| t.parse::<f64>().map_err(|_| err(format!("'{t}' is not a number"))))
        .collect::<Result<_, _>>()?;
    if values.len() != count {
        return Err(err(format!("the count says {count} numbers but {} follow", values.len())));
    }
    if !count.is_multiple_of(group) {
        return Err(err(format!("{count} numbers do not make groups of {group}")));
    }
    Ok(values.chunks(group).map(<[f64]>::to_vec).collect())
}

/// One element's attributes, XML entities decoded.
fn attributes(element: &str) -> Vec<(String, String)> {
    let mut out = Vec::new();
    let mut rest = element;
    while let Some(eq) = rest.find("=\"") {
        let key = rest[..eq].trim().rsplit(char::is_whitespace).next().unwrap_or("").to_string();
        let after = &rest[eq + 2..];
        let Some(end) = after.find('"') else { break };
        let value = after[..end]
            .replace("&quot;", "\"")
            .replace("&apos;", "'")
            .replace("&lt;", "<")
            .replace("&gt;", ">")
            .replace("&amp;", "&");
        out.push((key, value));
        rest = &after[end + 1..];
    }
    out
}

struct Fields<'a> {
    path: &'a Path,
    name: String,
    attrs: Vec<(String, String)>,
}

impl Fields<'_> {
    fn get(&self, key: &str) -> Option<&str> {
        self.attrs.iter().find(|(k, _)| k == key).map(|(_, v)| v.as_str())
    }

    fn number(&self, key: &str, default: f32) -> Result<f32, PresetError> {
        match self.get(key) {
            None => Ok(default),
            Some(v) => v.trim().parse().map_err(|_| {
                PresetError::invalid(self.path, Some(&self.name), Some(key), format!("'{v}' is not a number"))
            }),
        }
    }

    fn list(&self, key: &str, group: usize) -> Result<Vec<Vec<f64>>, PresetError> {
        match self.get(key) {
            None => Ok(Vec::new()),
            Some(v) => number_list(self.path, &self.name, key, v, group),
        }
    }
}

fn shading(mode: Mode, ambient: f32, diffuse: f32, specular: f32, power: f32) -> ShadingSpec {
    let phong = crate::frame::Shading { ambient, diffuse, specular, specular_power: power };
    ShadingSpec { mode, phong, gradient_specular: false }
}

/// Every `VolumeProperty` of a Slicer `presets.xml`.
pub fn read_xml(path: &Path, text: &str) -> Result<Vec<Preset>, PresetError> {
    let mut presets = Vec::new();
    let mut rest = text;
    while let Some(start) = rest.find("<VolumeProperty") {
        let after = &rest[start..];
        let end = after
            .find('>')
            .ok_or_else(|| PresetError::invalid(path, None, None, "a VolumeProperty element is not closed"))?;
        let attrs = attributes(&after["<VolumeProperty".len()..end]);
        let name = attrs
            .iter()
            .find(|(k, _)| k == "name")
            .map(|(_, v)| v.clone())
            .unwrap_or_else(|| format!("preset {}", presets.len() + 1));
        let f = Fields { path, name, attrs };
        presets.push(from_fields(&f)?);
        rest = &after[end..];
    }
    if presets.is_empty() {
        return Err(PresetError::invalid(path, None, None, "no VolumeProperty elements"));
    }
    Ok(presets)
}

fn from_fields(f: &Fields) -> Result<Preset, PresetError> {
    let transfer = TransferSpec {
        colour: f.list("colorTransfer", 4)?,
        opacity: f.list("scalarOpacity", 2)?,
        gradient_opacity: f.list("gradientOpacity", 2)?,
    };
    transfer.validate().map_err(|(field, reason)| PresetError::invalid(f.path, Some(&f.name), Some(field), reason))?;
    // effectiveRange is informative only; CT-X-ray's is malformed ("-250.0.0 1550.0") and is ignored.
    let shaded = f.get("shade").is_none_or(|v| v.trim() != "0");
    let mode = if f.name.contains("MIP") {
        Mode::Mip
    } else if shaded {
        Mode::Mdos
    } else {
        Mode::Slicing
    };
    Ok(Preset {
        name: f.name.clone(),
        modality: modality(&f.name),
        source: format!("3D Slicer presets.xml, VolumeProperty \"{}\" ({})", f.name, f.path.display()),
        transfer_function: transfer,
        shading: shading(
            mode,
            f.number("ambient", 0.1)?,
            f.number("diffuse", 0.9)?,
            f.number("specular", 0.2)?,
            f.number("specularPower", 10.0)?,
        ),
        light: Default::default(),
        slice_spacing_voxels: 0.5,
        window: None,
        clip_planes: Vec::new(),
    })
}

/// Slicer's legacy `.vp`: interpolation, shade, diffuse, ambient, specular,
/// specular power, then the scalar opacity, gradient opacity and colour
/// lists, one per line (vtkMRMLVolumePropertyStorageNode).
pub fn read_vp(path: &Path, text: &str) -> Result<Preset, PresetError> {
    let name = path.file_name().map(|n| n.to_string_lossy().trim_end_matches(".vp").to_string()).unwrap_or_default();
    let lines: Vec<&str> = text.lines().map(str::trim).collect();
    let field_names = [
        "interpolation",
        "shade",
        "diffuse",
        "ambient",
        "specular",
        "specularPower",
        "scalarOpacity",
        "gradientOpacity",
        "colorTransfer",
    ];
    if lines.len() < field_names.len() {
        return Err(PresetError::invalid(
            path,
            Some(&name),
            Some(field_names[lines.len().min(8)]),
            format!("missing: the file has {} lines, a .vp has 9", lines.len()),
        ));
    }
    let attrs = field_names.iter().zip(&lines).map(|(k, v)| (k.to_string(), v.to_string())).collect();
    let f = Fields { path, name, attrs };
    let mut preset = from_fields(&f)?;
    preset.source = format!("3D Slicer volume property file {}", path.display());
    Ok(preset)
}

/// Slicer's `.vp.json` (vtkMRMLVolumePropertyJsonStorageNode): the first
/// component of each entry of `volumeProperties`.
pub fn read_vp_json(path: &Path, json: &serde_json::Value) -> Result<Vec<Preset>, PresetError> {
    let stem = path
        .file_name()
        .map(|n| n.to_string_lossy().trim_end_matches(".json").trim_end_matches(".vp").to_string())
        .unwrap_or_default();
    let entries = json["volumeProperties"]
        .as_array()
        .ok_or_else(|| PresetError::invalid(path, None, Some("volumeProperties"), "not an array"))?;
    entries
        .iter()
        .enumerate()
        .map(|(i, entry)| {
            let name = entry["name"]
                .as_str()
                .map(str::to_string)
                .unwrap_or_else(|| if entries.len() == 1 { stem.clone() } else { format!("{stem} {}", i + 1) });
            let err = |field: &str, reason: &str| PresetError::invalid(path, Some(&name), Some(field), reason);
            let component = &entry["components"][0];
            if component.is_null() {
                return Err(err("components", "no component"));
            }
            let points = |field: &str, keys: &[&str]| -> Result<Vec<Vec<f64>>, PresetError> {
                let Some(list) = component[field]["points"].as_array() else { return Ok(Vec::new()) };
                list.iter()
                    .map(|p| {
                        let mut v = vec![p["x"].as_f64().ok_or_else(|| err(field, "a point has no x"))?];
                        for k in keys {
                            match (k, &p[*k]) {
                                (&"color", serde_json::Value::Array(c)) if c.len() == 3 => {
                                    v.extend(c.iter().map(|x| x.as_f64().unwrap_or(0.0)));
                                }
                                (&"color", _) => return Err(err(field, "a point's color is not [r, g, b]")),
                                (_, value) => {
                                    v.push(value.as_f64().ok_or_else(|| err(field, &format!("a point has no {k}")))?);
                                }
                            }
                        }
                        let m = p["midpoint"].as_f64().unwrap_or(0.5);
                        let s = p["sharpness"].as_f64().unwrap_or(0.0);
                        if (m, s) != (0.5, 0.0) {
                            v.extend([m, s]);
                        }
                        Ok(v)
                    })
                    .collect()
            };
            let transfer = TransferSpec {
                colour: points("rgbTransferFunction", &["color"])?,
                opacity: points("scalarOpacity", &["y"])?,
                gradient_opacity: points("gradientOpacity", &["y"])?,
            };
            transfer
                .validate()
                .map_err(|(field, reason)| PresetError::invalid(path, Some(&name), Some(field), reason))?;
            let lighting = &component["lighting"];
            let num = |k: &str, d: f32| lighting[k].as_f64().map_or(d, |v| v as f32);
            let shaded = component["shade"].as_bool().unwrap_or(true);
            Ok(Preset {
                modality: modality(&name),
                source: format!("3D Slicer volume property JSON {}", path.display()),
                transfer_function: transfer,
                shading: shading(
                    if shaded { Mode::Mdos } else { Mode::Slicing },
                    num("ambient", 0.1),
                    num("diffuse", 0.9),
                    num("specular", 0.2),
                    num("specularPower", 10.0),
                ),
                light: Default::default(),
                slice_spacing_voxels: 0.5,
                window: None,
                clip_planes: Vec::new(),
                name,
            })
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn xml_attributes_and_lists() {
        let xml = r#"<x><VolumeProperty name="CT-A&amp;B" shade="1" ambient="0.2" diffuse="0.8" specular="0.1" specularPower="5"
            scalarOpacity="4 -100 0 100 1" gradientOpacity="4 0 1 255 1" colorTransfer="8 -100 0 0 0 100 1 1 1" effectiveRange="-250.0.0 1550.0"/></x>"#;
        let p = read_xml(Path::new("t.xml"), xml).unwrap();
        assert_eq!(p.len(), 1);
        assert_eq!(p[0].name, "CT-A&B");
        assert_eq!(p[0].shading.phong.ambient, 0.2);
        assert_eq!(p[0].transfer_function.opacity, vec![vec![-100.0, 0.0], vec![100.0, 1.0]]);
        assert_eq!(p[0].transfer_function.colour.len(), 2);
    }

    #[test]
    fn malformed_lists_name_preset_and_field() {
        let xml = r#"<VolumeProperty name="Bad" scalarOpacity="5 0 0 1 1" colorTransfer="4 0 0 0 0"/>"#;
        let e = read_xml(Path::new("bad.xml"), xml).unwrap_err().to_string();
        assert!(
            e.contains("bad.xml") && e.contains("'Bad'") && e.contains("'scalarOpacity'") && e.contains("count says 5"),
            "{e}"
        );
    }

    #[test]
    fn legacy_vp_reads_diffuse_before_ambient() {
        let vp = "1\n1\n0.42\n0.44\n0.46\n38.5\n4 -17 0 235 1\n4 -17 1 235 1\n8 -17 1 0 0 235 1 1 1\n";
        let p = read_vp(Path::new("look.vp"), vp).unwrap();
        assert_eq!(
            (
                p.shading.phong.diffuse,
                p.shading.phong.ambient,
                p.shading.phong.specular,
                p.shading.phong.specular_power
            ),
            (0.42, 0.44, 0.46, 38.5)
        );
        assert_eq!(p.name, "look");
    }
}
