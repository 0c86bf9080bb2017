//! ParaView / VolView / vtk.js colour-map JSON: an array of presets (or one
//! object), each with `Name`, `RGBPoints` (x, r, g, b …) and opacity as
//! `Points` (x, α, midpoint, sharpness …, ParaView) or `OpacityPoints`
//! (x, α …, vtk.js). `AbsoluteRange` and `EffectiveRange` are read as
//! information only: penumbra's points are always in data values.

use super::PresetError;
use super::model::{Preset, PresetModality, TransferSpec};
use serde_json::{Value, json};
use std::path::Path;

fn numbers(path: &Path, name: &str, field: &str, v: &Value) -> Result<Vec<f64>, PresetError> {
    let err = |reason: &str| PresetError::invalid(path, Some(name), Some(field), reason);
    v.as_array()
        .ok_or_else(|| err("not an array of numbers"))?
        .iter()
        .map(|x| x.as_f64().ok_or_else(|| err("holds something that is not a number")))
        .collect()
}

fn groups(path: &Path, name: &str, field: &str, values: Vec<f64>, n: usize) -> Result<Vec<Vec<f64>>, PresetError> {
    if !values.len().is_multiple_of(n) {
        return Err(PresetError::invalid(
            path,
            Some(name),
            Some(field),
            format!("{} numbers do not make groups of {n}", values.len()),
        ));
    }
    Ok(values.chunks(n).map(<[f64]>::to_vec).collect())
}

/// Every preset in the file.
pub fn read(path: &Path, json: &Value) -> Result<Vec<Preset>, PresetError> {
    let items: Vec<&Value> = match json {
        Value::Array(a) => a.iter().collect(),
        other => vec![other],
    };
    let mut presets = Vec::new();
    for (i, item) in items.into_iter().enumerate() {
        let name = item["Name"].as_str().map(str::to_string).unwrap_or_else(|| format!("preset {}", i + 1));
        if item.get("RGBPoints").is_none() {
            return Err(PresetError::invalid(path, Some(&name), Some("RGBPoints"), "missing"));
        }
        let colour = groups(path, &name, "RGBPoints", numbers(path, &name, "RGBPoints", &item["RGBPoints"])?, 4)?;
        let opacity = if let Some(points) = item.get("Points") {
            groups(path, &name, "Points", numbers(path, &name, "Points", points)?, 4)?
                .into_iter()
                .map(|p| if (p[2], p[3]) == (0.5, 0.0) { p[..2].to_vec() } else { p })
                .collect()
        } else if let Some(points) = item.get("OpacityPoints") {
            groups(path, &name, "OpacityPoints", numbers(path, &name, "OpacityPoints", points)?, 2)?
        } else {
            // A colour map without opacity: opaque where it is defined.
            colour.iter().map(|c| vec![c[0], 1.0]).collect()
        };
        let transfer = TransferSpec { colour, opacity, gradient_opacity: Vec::new() };
        transfer.validate().map_err(|(field, reason)| PresetError::invalid(path, Some(&name), Some(field), reason))?;
        let group = item["Modality"].as_str().or(item["Category"].as_str()).unwrap_or("");
        let modality = PresetModality::from_name(group).unwrap_or(PresetModality::Other);
        presets.push(Preset {
            name,
            modality,
            source: format!("ParaView/VolView colour-map JSON {}", path.display()),
            transfer_function: transfer,
            shading: Default::default(),
            light: Default::default(),
            slice_spacing_voxels: 0.5,
            window: None,
            clip_planes: Vec::new(),
        });
    }
    Ok(presets)
}

/// A ParaView colour-map JSON array holding `preset` (colour segments
/// become linear: ParaView's `RGBPoints` carry no midpoint or sharpness).
pub fn to_paraview_json(preset: &Preset) -> String {
    let tf = &preset.transfer_function;
    let rgb: Vec<f64> = tf.colour.iter().flat_map(|p| p[..4].to_vec()).collect();
    let points: Vec<f64> = tf
        .opacity
        .iter()
        .flat_map(|p| match p.as_slice() {
            [x, a, m, s] => vec![*x, *a, *m, *s],
            [x, a, ..] => vec![*x, *a, 0.5, 0.0],
            _ => vec![],
        })
        .collect();
    let value = json!([{
        "Name": preset.name,
        "Creator": "penumbra",
        "Modality": preset.modality.name(),
        "ColorSpace": "RGB",
        "RGBPoints": rgb,
        "Points": points,
    }]);
    serde_json::to_string_pretty(&value).expect("JSON values serialise")
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn reads_paraview_and_vtkjs_forms() {
        let pv = json!([
            {"Name": "A", "RGBPoints": [0, 0, 0, 0, 10, 1, 1, 1], "Points": [0, 0, 0.5, 0, 10, 1, 0.3, 0.2]},
            {"Name": "B", "RGBPoints": [0, 1, 0, 0, 5, 0, 1, 0], "OpacityPoints": [0, 0, 5, 0.5], "EffectiveRange": [0, 5]}
        ]);
        let p = read(Path::new("maps.json"), &pv).unwrap();
        assert_eq!(p.len(), 2);
        assert_eq!(p[0].transfer_function.opacity, vec![vec![0.0, 0.0], vec![10.0, 1.0, 0.3, 0.2]]);
        assert_eq!(p[1].transfer_function.opacity, vec![vec![0.0, 0.0], vec![5.0, 0.5]]);
    }

    #[test]
    fn missing_or_odd_fields_are_named() {
        let e = read(Path::new("m.json"), &json!({"Name": "C", "RGBPoints": [0, 1, 2]})).unwrap_err().to_string();
        assert!(e.contains("m.json") && e.contains("'C'") && e.contains("'RGBPoints'"), "{e}");
        let e = read(Path::new("m.json"), &json!({"Name": "D"})).unwrap_err().to_string();
        assert!(e.contains("'RGBPoints'") && e.contains("missing"), "{e}");
    }
}
