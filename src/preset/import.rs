//! Reading preset files of any supported kind.

use super::model::Preset;
use super::{PresetError, paraview, slicer};
use std::path::Path;

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ImportFormat {
    Penumbra,
    SlicerXml,
    SlicerVp,
    SlicerVpJson,
    ParaView,
}

/// Files larger than this are not presets.
const MAX_PRESET_FILE_BYTES: u64 = 16 << 20;

/// Every preset in `path`, and the format it was read as.
pub fn import_file(path: &Path) -> Result<(Vec<Preset>, ImportFormat), PresetError> {
    let io = |e| PresetError::Io { path: path.to_path_buf(), source: e };
    let meta = std::fs::metadata(path).map_err(io)?;
    if !meta.is_file() {
        // A pipe or device would block the read or never end.
        return Err(PresetError::invalid(path, None, None, "not a regular file"));
    }
    let len = meta.len();
    if len > MAX_PRESET_FILE_BYTES {
        return Err(PresetError::invalid(path, None, None, format!("{len} bytes is too large for a preset file")));
    }
    let text = std::fs::read_to_string(path).map_err(io)?;
    let name = path.file_name().map(|n| n.to_string_lossy().to_ascii_lowercase()).unwrap_or_default();
    if name.ends_with(".vp") {
        return Ok((vec![slicer::read_vp(path, &text)?], ImportFormat::SlicerVp));
    }
    let trimmed = text.trim_start();
    if trimmed.starts_with('<') {
        return Ok((slicer::read_xml(path, &text)?, ImportFormat::SlicerXml));
    }
    let json: serde_json::Value = serde_json::from_str(&text)
        .map_err(|e| PresetError::invalid(path, None, None, format!("not XML, .vp or valid JSON: {e}")))?;
    if json.get("volumeProperties").is_some() {
        return Ok((slicer::read_vp_json(path, &json)?, ImportFormat::SlicerVpJson));
    }
    let is_penumbra = |v: &serde_json::Value| v.get("transfer_function").is_some();
    let penumbra = match &json {
        serde_json::Value::Array(items) if !items.is_empty() && items.iter().all(is_penumbra) => Some(items.clone()),
        v if is_penumbra(v) => Some(vec![v.clone()]),
        _ => None,
    };
    if let Some(items) = penumbra {
        let presets = items
            .into_iter()
            .map(|item| {
                let name = item["name"].as_str().map(str::to_string);
                let p: Preset = serde_json::from_value(item)
                    .map_err(|e| PresetError::invalid(path, name.as_deref(), None, e.to_string()))?;
                p.validate()
                    .map_err(|(field, reason)| PresetError::invalid(path, Some(&p.name), Some(field), reason))?;
                Ok(p)
            })
            .collect::<Result<_, PresetError>>()?;
        return Ok((presets, ImportFormat::Penumbra));
    }
    Ok((paraview::read(path, &json)?, ImportFormat::ParaView))
}
