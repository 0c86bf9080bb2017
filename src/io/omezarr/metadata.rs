//! The OME-Zarr (NGFF) multiscales metadata, 0.4 and 0.5: parsed from the
//! root group's attributes into what the loader needs, every inconsistency
//! a sentence. Pure (JSON in, a [`Multiscale`] or an error out): the fuzz
//! target `omezarr_metadata` drives it with arbitrary bytes.

use serde_json::Value;

/// What an axis holds (NGFF `type`; names stand in where it is missing).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum AxisKind {
    Space,
    Time,
    Channel,
}

#[derive(Clone, Debug, PartialEq)]
pub struct Axis {
    pub name: String,
    pub kind: AxisKind,
    /// Millimetres (space) or seconds (time) per unit of the metadata;
    /// `None` where no unit is given.
    pub to_mm_or_s: Option<f64>,
}

/// One resolution level: its array's path and its coordinate
/// transformations folded into a scale and a translation per axis (in the
/// metadata's units).
#[derive(Clone, Debug, PartialEq)]
pub struct Dataset {
    pub path: String,
    pub scale: Vec<f64>,
    pub translation: Vec<f64>,
}

/// The first multiscale image of a store (NGFF allows several; the first
/// is the one viewers show).
#[derive(Clone, Debug, PartialEq)]
pub struct Multiscale {
    pub version: String,
    pub axes: Vec<Axis>,
    /// Finest first, as NGFF orders them.
    pub datasets: Vec<Dataset>,
    /// The patient frame penumbra's writer keeps (other readers ignore it).
    pub patient: Option<PatientFrame>,
}

/// penumbra's own attributes (`"penumbra"` beside `"ome"`): what OME-Zarr
/// cannot say, so its own stores read back exactly.
#[derive(Clone, Debug, PartialEq)]
pub struct PatientFrame {
    /// Columns: the LPS directions of the x, y and z index axes.
    pub direction: [[f64; 3]; 3],
    /// The centre of the finest level's first voxel, LPS mm.
    pub origin_mm: [f64; 3],
    pub modality: Option<String>,
}

/// Millimetres per unit for NGFF's spatial units (UDUNITS-2 names);
/// seconds per unit for its time units.
fn unit_factor(kind: AxisKind, unit: &str) -> Option<f64> {
    // NGFF 0.4/0.5's list (UDUNITS-2 names).
    let space = [
        ("yoctometer", 1e-21),
        ("zeptometer", 1e-18),
        ("attometer", 1e-15),
        ("femtometer", 1e-12),
        ("picometer", 1e-9),
        ("angstrom", 1e-7),
        ("nanometer", 1e-6),
        ("micrometer", 1e-3),
        ("micron", 1e-3),
        ("millimeter", 1.0),
        ("centimeter", 10.0),
        ("decimeter", 100.0),
        ("meter", 1e3),
        ("decameter", 1e4),
        ("hectometer", 1e5),
        ("kilometer", 1e6),
        ("megameter", 1e9),
        ("gigameter", 1e12),
        ("terameter", 1e15),
        ("petameter", 1e18),
        ("exameter", 1e21),
        ("zettameter", 1e24),
        ("yottameter", 1e27),
        ("inch", 25.4),
        ("foot", 304.8),
        ("yard", 914.4),
        ("mile", 1_609_344.0),
        ("parsec", 3.0857e19),
    ];
    let time = [
        ("yoctosecond", 1e-24),
        ("zeptosecond", 1e-21),
        ("attosecond", 1e-18),
        ("femtosecond", 1e-15),
        ("picosecond", 1e-12),
        ("nanosecond", 1e-9),
        ("microsecond", 1e-6),
        ("millisecond", 1e-3),
        ("centisecond", 1e-2),
        ("decisecond", 1e-1),
        ("second", 1.0),
        ("decasecond", 1e1),
        ("hectosecond", 1e2),
        ("minute", 60.0),
        ("kilosecond", 1e3),
        ("hour", 3600.0),
        ("day", 86400.0),
    ];
    let table: &[(&str, f64)] = match kind {
        AxisKind::Space => &space,
        AxisKind::Time => &time,
        AxisKind::Channel => &[],
    };
    table.iter().find(|(name, _)| *name == unit).map(|(_, f)| *f)
}

/// [`parse`] of the root group's attributes as JSON text.
pub fn parse_json(bytes: &[u8]) -> Result<Multiscale, String> {
    let attributes: Value = serde_json::from_slice(bytes).map_err(|e| format!("the attributes are not JSON: {e}"))?;
    parse(&attributes)
}

/// The `multiscales` of a root group's attributes: `attributes.ome` in
/// 0.5, the attributes themselves in 0.4.
pub fn parse(attributes: &Value) -> Result<Multiscale, String> {
    let (ome, version_at_top) = match attributes.get("ome") {
        Some(ome) => (ome, ome.get("version")),
        None => (attributes, None),
    };
    let all = ome
        .get("multiscales")
        .ok_or("no OME-Zarr multiscales in the root group's attributes (not an OME-Zarr image?)")?;
    let first = all.as_array().and_then(|a| a.first()).ok_or("'multiscales' is not a list with an image")?;
    let version = version_at_top
        .or_else(|| first.get("version"))
        .and_then(Value::as_str)
        .ok_or("the OME-Zarr version is missing")?
        .to_string();
    if !matches!(version.as_str(), "0.4" | "0.5") {
        return Err(format!("OME-Zarr version {version} is not read (0.4 and 0.5 are)"));
    }
    let axes = first.get("axes").and_then(Value::as_array).ok_or("'axes' is missing or not a list")?;
    let axes = axes.iter().map(parse_axis).collect::<Result<Vec<_>, _>>()?;
    check_axes(&axes)?;
    let global = transformations(first.get("coordinateTransformations"), axes.len(), "the multiscale")?;
    let datasets = first.get("datasets").and_then(Value::as_array).ok_or("'datasets' is missing or not a list")?;
    if datasets.is_empty() {
        return Err("'datasets' is empty: the image has no resolution level".to_string());
    }
    let datasets = datasets
        .iter()
        .enumerate()
        .map(|(i, d)| parse_dataset(i, d, axes.len(), &global))
        .collect::<Result<Vec<_>, _>>()?;
    let patient = attributes.get("penumbra").map(parse_patient).transpose()?;
    Ok(Multiscale { version, axes, datasets, patient })
}

fn parse_axis(axis: &Value) -> Result<Axis, String> {
    let name = axis.get("name").and_then(Value::as_str).ok_or("an axis has no name")?.to_string();
    let kind = match (axis.get("type").and_then(Value::as_str), name.as_str()) {
        (Some("space"), _) | (None, "x" | "y" | "z") => AxisKind::Space,
        (Some("time"), _) | (None, "t") => AxisKind::Time,
        (Some("channel"), _) | (None, "c") => AxisKind::Channel,
        (other, _) => return Err(format!("axis '{name}' has type {other:?}, not space, time or channel")),
    };
    let to_mm_or_s = match axis.get("unit").and_then(Value::as_str) {
        None => None,
        Some(unit) => Some(unit_factor(kind, unit).ok_or_else(|| format!("axis '{name}' has unknown unit '{unit}'"))?),
    };
    Ok(Axis { name, kind, to_mm_or_s })
}

/// NGFF's order: an optional time axis, an optional channel axis, then two
/// or three space axes.
fn check_axes(axes: &[Axis]) -> Result<(), String> {
    let kinds: Vec<AxisKind> = axes.iter().map(|a| a.kind).collect();
    let space = kinds.iter().filter(|k| **k == AxisKind::Space).count();
    let leading = &kinds[..kinds.len() - space.min(kinds.len())];
    let ordered = matches!(leading, [] | [AxisKind::Time] | [AxisKind::Channel] | [AxisKind::Time, AxisKind::Channel]);
    if !(2..=3).contains(&space) || !ordered {
        let names: Vec<&str> = axes.iter().map(|a| a.name.as_str()).collect();
        return Err(format!(
            "axes {names:?} are not [t,] [c,] then 2 or 3 space axes (NGFF's order; penumbra reads images of that shape)"
        ));
    }
    Ok(())
}

/// A list of NGFF coordinate transformations folded into (scale,
/// translation): a scale then an optional translation, as NGFF allows.
fn transformations(list: Option<&Value>, n: usize, whose: &str) -> Result<(Vec<f64>, Vec<f64>), String> {
    let mut scale = vec![1.0; n];
    let mut translation = vec![0.0; n];
    let Some(list) = list else { return Ok((scale, translation)) };
    let list = list.as_array().ok_or_else(|| format!("{whose}'s coordinateTransformations is not a list"))?;
    for t in list {
        let kind = t.get("type").and_then(Value::as_str).unwrap_or("");
        let values = |key: &str| -> Result<Vec<f64>, String> {
            let v = t.get(key).and_then(Value::as_array).ok_or_else(|| {
                format!("{whose}'s {kind} transformation has no '{key}' list (a 'path' to a file is not read)")
            })?;
            let v: Option<Vec<f64>> = v.iter().map(Value::as_f64).collect();
            match v {
                Some(v) if v.len() == n && v.iter().all(|x| x.is_finite()) => Ok(v),
                _ => Err(format!("{whose}'s {kind} has not {n} finite numbers, one per axis")),
            }
        };
        match kind {
            "scale" => {
                let s = values("scale")?;
                if s.iter().any(|x| *x <= 0.0) {
                    return Err(format!("{whose}'s scale {s:?} has a value that is not positive"));
                }
                scale = scale.iter().zip(&s).map(|(a, b)| a * b).collect();
                translation = translation.iter().zip(&s).map(|(a, b)| a * b).collect();
            }
            "translation" => {
                translation = translation.iter().zip(values("translation")?).map(|(a, b)| a + b).collect();
            }
            "identity" => {}
            other => return Err(format!("{whose} has a '{other}' transformation (scale and translation are read)")),
        }
    }
    Ok((scale, translation))
}

fn parse_dataset(i: usize, d: &Value, n: usize, global: &(Vec<f64>, Vec<f64>)) -> Result<Dataset, String> {
    let path = d.get("path").and_then(Value::as_str).ok_or_else(|| format!("dataset {i} has no path"))?;
    if path.is_empty() || path.split('/').any(|part| part.is_empty() || part == "." || part == "..") {
        return Err(format!("dataset {i}'s path '{path}' is not a path inside the store"));
    }
    let whose = format!("dataset '{path}'");
    let (scale, translation) = transformations(d.get("coordinateTransformations"), n, &whose)?;
    // The multiscale's own transformations apply after the dataset's.
    let (gs, gt) = global;
    Ok(Dataset {
        path: path.to_string(),
        scale: scale.iter().zip(gs).map(|(a, b)| a * b).collect(),
        translation: translation.iter().zip(gs).zip(gt).map(|((a, s), t)| a * s + t).collect(),
    })
}

fn parse_patient(p: &Value) -> Result<PatientFrame, String> {
    let numbers = |key: &str, n: usize| -> Result<Vec<f64>, String> {
        let v: Option<Vec<f64>> =
            p.get(key).and_then(Value::as_array).and_then(|a| a.iter().map(Value::as_f64).collect());
        v.filter(|v| v.len() == n && v.iter().all(|x| x.is_finite()))
            .ok_or_else(|| format!("penumbra's '{key}' is not {n} finite numbers"))
    };
    let d = numbers("direction", 9)?;
    let o = numbers("origin_mm", 3)?;
    Ok(PatientFrame {
        direction: [[d[0], d[1], d[2]], [d[3], d[4], d[5]], [d[6], d[7], d[8]]],
        origin_mm: [o[0], o[1], o[2]],
        modality: p.get("modality").and_then(Value::as_str).map(str::to_string),
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use serde_json::json;

    fn v04() -> Value {
        json!({"multiscales": [{
            "version": "0.4",
            "axes": [{"name": "t", "type": "time", "unit": "millisecond"},
                     {"name": "z", "type": "space", "unit": "micrometer"},
                     {"name": "y", "type": "space", "unit": "micrometer"},
                     {"name": "x", "type": "space"}],
            "datasets": [
                {"path": "0", "coordinateTransformations": [{"type": "scale", "scale": [40, 2, 1, 1]}]},
                {"path": "1", "coordinateTransformations": [{"type": "scale", "scale": [40, 4, 2, 2]},
                                                           {"type": "translation", "translation": [0, 1, 0.5, 0.5]}]}],
            "coordinateTransformations": [{"type": "scale", "scale": [1, 1, 1, 3]}]
        }]})
    }

    #[test]
    fn a_v04_image_with_time_units_and_a_global_scale() {
        let m = parse(&v04()).unwrap();
        assert_eq!(m.version, "0.4");
        let kinds: Vec<_> = m.axes.iter().map(|a| a.kind).collect();
        assert_eq!(kinds, [AxisKind::Time, AxisKind::Space, AxisKind::Space, AxisKind::Space]);
        assert_eq!(m.axes.iter().map(|a| a.to_mm_or_s).collect::<Vec<_>>(), [Some(1e-3), Some(1e-3), Some(1e-3), None]);
        assert_eq!(m.datasets[0].scale, [40.0, 2.0, 1.0, 3.0]);
        assert_eq!(m.datasets[1].scale, [40.0, 4.0, 2.0, 6.0]);
        assert_eq!(m.datasets[1].translation, [0.0, 1.0, 0.5, 1.5]);
        assert_eq!(m.patient, None);
    }

    #[test]
    fn a_v05_image_under_ome_with_penumbras_patient_frame() {
        let attrs = json!({
            "ome": {"version": "0.5", "multiscales": [{
                "axes": [{"name": "z", "type": "space", "unit": "millimeter"},
                         {"name": "y", "type": "space", "unit": "millimeter"},
                         {"name": "x", "type": "space", "unit": "millimeter"}],
                "datasets": [{"path": "s0", "coordinateTransformations": [{"type": "scale", "scale": [2, 1, 1]}]}]}]},
            "penumbra": {"direction": [0, 1, 0, -1, 0, 0, 0, 0, 1], "origin_mm": [10, -20, 30.5], "modality": "CT"}
        });
        let m = parse(&attrs).unwrap();
        assert_eq!(m.version, "0.5");
        let p = m.patient.unwrap();
        assert_eq!(p.direction, [[0.0, 1.0, 0.0], [-1.0, 0.0, 0.0], [0.0, 0.0, 1.0]]);
        assert_eq!((p.origin_mm, p.modality.as_deref()), ([10.0, -20.0, 30.5], Some("CT")));
    }

    #[test]
    fn inconsistent_metadata_is_refused_with_a_reason() {
        let cases: Vec<(Value, &str)> = vec![
            (json!({}), "no OME-Zarr multiscales"),
            (json!({"multiscales": []}), "not a list with an image"),
            (json!({"multiscales": [{"version": "0.3", "axes": [], "datasets": []}]}), "0.3 is not read"),
            (json!({"multiscales": [{"version": "0.4", "axes": [{"name": "x"}], "datasets": []}]}), "2 or 3 space"),
            (
                json!({"multiscales": [{"version": "0.4",
                    "axes": [{"name": "z"}, {"name": "t"}, {"name": "y"}, {"name": "x"}], "datasets": []}]}),
                "NGFF's order",
            ),
            (
                json!({"multiscales": [{"version": "0.4",
                    "axes": [{"name": "y", "unit": "lightyear"}, {"name": "x"}], "datasets": []}]}),
                "unknown unit 'lightyear'",
            ),
            (
                json!({"multiscales": [{"version": "0.4", "axes": [{"name": "y"}, {"name": "x"}], "datasets": []}]}),
                "empty",
            ),
            (
                json!({"multiscales": [{"version": "0.4", "axes": [{"name": "y"}, {"name": "x"}],
                    "datasets": [{"path": "0", "coordinateTransformations": [{"type": "scale", "scale": [1]}]}]}]}),
                "not 2 finite numbers",
            ),
            (
                json!({"multiscales": [{"version": "0.4", "axes": [{"name": "y"}, {"name": "x"}],
                    "datasets": [{"path": "0", "coordinateTransformations": [{"type": "scale", "scale": [1, 0]}]}]}]}),
                "not positive",
            ),
            (
                json!({"multiscales": [{"version": "0.4", "axes": [{"name": "y"}, {"name": "x"}],
                    "datasets": [{"path": "../../etc"}]}]}),
                "not a path inside the store",
            ),
        ];
        for (attrs, expected) in cases {
            let e = parse(&attrs).unwrap_err();
            assert!(e.contains(expected), "{attrs}: {e}");
        }
    }
}
