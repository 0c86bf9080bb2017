//! The preset model and its JSON form.

use crate::frame::{FrameParams, Mode, Shading};
use crate::geometry::{ClipPlane, Clipping, Light, LightFrame, MAX_CLIP_PLANES};
use crate::shading::Falloff;
use crate::transfer::{ColourPoint, OpacityPoint, Segment, TransferFunction, WindowLevel};
use glam::DVec3;
use serde::{Deserialize, Deserializer, Serialize, Serializer};

/// Modality groups for the preset picker.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
pub enum PresetModality {
    #[serde(rename = "CT")]
    Ct,
    #[serde(rename = "CTA")]
    Cta,
    #[serde(rename = "MR")]
    Mr,
    #[serde(rename = "US")]
    Us,
    #[serde(rename = "micro-CT")]
    MicroCt,
    #[serde(rename = "other")]
    Other,
}

impl PresetModality {
    pub const ALL: [PresetModality; 6] = [
        PresetModality::Ct,
        PresetModality::Cta,
        PresetModality::Mr,
        PresetModality::Us,
        PresetModality::MicroCt,
        PresetModality::Other,
    ];

    /// From a group name (as `name` writes it, MRI and micro-CT spellings too).
    pub fn from_name(s: &str) -> Option<PresetModality> {
        let s = s.trim().to_ascii_lowercase();
        PresetModality::ALL.into_iter().find(|m| m.name().to_ascii_lowercase() == s).or(match s.as_str() {
            "mri" => Some(PresetModality::Mr),
            "microct" | "uct" | "micro ct" => Some(PresetModality::MicroCt),
            _ => None,
        })
    }

    /// The group a volume of `modality` belongs to.
    pub fn for_volume(modality: crate::volume::Modality) -> PresetModality {
        use crate::volume::Modality as M;
        match modality {
            M::Ct => PresetModality::Ct,
            M::Mr => PresetModality::Mr,
            M::Us => PresetModality::Us,
            _ => PresetModality::Other,
        }
    }

    /// Whether presets of this group suit a volume of `modality` (CTA and
    /// micro-CT looks work on CT values too; a volume of unknown modality
    /// gets only modality-free looks unless the user picks one).
    pub fn matches(self, modality: crate::volume::Modality) -> bool {
        let group = PresetModality::for_volume(modality);
        self == group || (group == PresetModality::Ct && matches!(self, PresetModality::Cta | PresetModality::MicroCt))
    }

    pub fn name(self) -> &'static str {
        match self {
            PresetModality::Ct => "CT",
            PresetModality::Cta => "CTA",
            PresetModality::Mr => "MR",
            PresetModality::Us => "US",
            PresetModality::MicroCt => "micro-CT",
            PresetModality::Other => "other",
        }
    }
}

/// A preset field that takes one of a few names: a misspelt one is
/// refused, naming the field and the names it takes.
trait Named: Copy + 'static {
    const FIELD: &'static str;
    const ALL: &'static [Self];
    fn name(self) -> &'static str;
}

impl Named for Mode {
    const FIELD: &'static str = "shading.mode";
    const ALL: &'static [Mode] = &Mode::ALL;
    fn name(self) -> &'static str {
        Mode::name(self)
    }
}

impl Named for Falloff {
    const FIELD: &'static str = "light.falloff";
    const ALL: &'static [Falloff] = &[Falloff::Linear, Falloff::Gaussian];
    fn name(self) -> &'static str {
        match self {
            Falloff::Linear => "linear",
            Falloff::Gaussian => "gaussian",
        }
    }
}

/// What a preset's light is fixed to.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub enum LightFrameName {
    /// The light moves with the view.
    #[default]
    Camera,
    /// Tilt and rotation are taken in the anterior view; the light stays
    /// with the patient.
    Patient,
}

impl Named for LightFrameName {
    const FIELD: &'static str = "light.frame";
    const ALL: &'static [LightFrameName] = &[LightFrameName::Camera, LightFrameName::Patient];
    fn name(self) -> &'static str {
        match self {
            LightFrameName::Camera => "camera",
            LightFrameName::Patient => "patient",
        }
    }
}

impl std::str::FromStr for LightFrameName {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        parse_named(s)
    }
}

impl std::str::FromStr for Falloff {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        parse_named(s)
    }
}

fn parse_named<T: Named>(s: &str) -> Result<T, String> {
    T::ALL.iter().copied().find(|v| v.name() == s).ok_or_else(|| {
        let names: Vec<_> = T::ALL.iter().map(|v| v.name()).collect();
        format!("{}: '{s}' is not one of {}", T::FIELD, names.join(", "))
    })
}

fn serialize_named<T: Named, S: Serializer>(value: &T, s: S) -> Result<S::Ok, S::Error> {
    s.serialize_str(value.name())
}

fn deserialize_named<'de, T: Named, D: Deserializer<'de>>(d: D) -> Result<T, D::Error> {
    let s = String::deserialize(d)?;
    parse_named(&s).map_err(serde::de::Error::custom)
}

/// How a preset shades: the mode, the Blinn–Phong coefficients (the keys
/// `ambient`, `diffuse`, `specular`, `specular_power` beside `mode`), and
/// whether surfaces get gradient specular. Missing keys take the defaults.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct ShadingSpec {
    /// mdos, dos, slicing, phong, raycast or mip.
    #[serde(serialize_with = "serialize_named", deserialize_with = "deserialize_named")]
    pub mode: Mode,
    #[serde(flatten)]
    pub phong: Shading,
    /// Gradient-weighted specular highlights on top of MDOS.
    pub gradient_specular: bool,
}

impl Default for ShadingSpec {
    fn default() -> Self {
        ShadingSpec { mode: Mode::Mdos, phong: Shading::default(), gradient_specular: false }
    }
}

/// A preset's light; missing keys take the defaults (a 37° cone, 37° from
/// the view direction, from the top left, with the camera, linear fall-off).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct LightSpec {
    pub aperture_deg: f64,
    pub tilt_deg: f64,
    pub rotation_deg: f64,
    /// camera or patient.
    #[serde(serialize_with = "serialize_named", deserialize_with = "deserialize_named")]
    pub frame: LightFrameName,
    /// linear or gaussian.
    #[serde(serialize_with = "serialize_named", deserialize_with = "deserialize_named")]
    pub falloff: Falloff,
}

impl Default for LightSpec {
    fn default() -> Self {
        LightSpec {
            aperture_deg: 37.0,
            tilt_deg: 37.0,
            rotation_deg: 135.0,
            frame: LightFrameName::Camera,
            falloff: Falloff::Linear,
        }
    }
}

impl LightSpec {
    /// The light and kernel fall-off; a patient-fixed light's tilt and
    /// rotation are taken in the anterior view, as `penumbra render` does.
    pub fn to_light(&self) -> (Light, Falloff) {
        let (tilt, rotation) = (self.tilt_deg.to_radians(), self.rotation_deg.to_radians());
        let frame = match self.frame {
            LightFrameName::Patient => {
                LightFrame::Patient { direction_in_world: Light::patient_direction_from_anterior(tilt, rotation) }
            }
            LightFrameName::Camera => LightFrame::Camera,
        };
        let light =
            Light { aperture_rad: self.aperture_deg.to_radians(), tilt_rad: tilt, rotation_rad: rotation, frame };
        (light, self.falloff)
    }
}

/// A clip plane in patient space (applied by the renderers that support clipping).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ClipPlaneSpec {
    pub point_mm: [f64; 3],
    pub normal: [f64; 3],
    #[serde(default = "yes")]
    pub enabled: bool,
    #[serde(default)]
    pub flip: bool,
}

fn yes() -> bool {
    true
}

impl ClipPlaneSpec {
    pub fn to_clip_plane(&self) -> ClipPlane {
        ClipPlane {
            point_mm: DVec3::from_array(self.point_mm),
            normal: DVec3::from_array(self.normal),
            enabled: self.enabled,
            flip: self.flip,
        }
    }

    pub fn from_clip_plane(p: &ClipPlane) -> ClipPlaneSpec {
        ClipPlaneSpec { point_mm: p.point_mm.to_array(), normal: p.normal.to_array(), enabled: p.enabled, flip: p.flip }
    }
}

/// Control points as JSON arrays: colour `[x, r, g, b]` and opacity `[x, α]`,
/// each optionally followed by the segment's midpoint and sharpness.
#[derive(Clone, Debug, PartialEq, Default, Serialize, Deserialize)]
pub struct TransferSpec {
    pub colour: Vec<Vec<f64>>,
    pub opacity: Vec<Vec<f64>>,
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub gradient_opacity: Vec<Vec<f64>>,
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Preset {
    pub name: String,
    pub modality: PresetModality,
    /// Where the numbers come from.
    pub source: String,
    pub transfer_function: TransferSpec,
    #[serde(default)]
    pub shading: ShadingSpec,
    #[serde(default)]
    pub light: LightSpec,
    /// Slice spacing as a fraction of the smallest voxel spacing.
    #[serde(default = "Preset::default_slice_spacing_voxels")]
    pub slice_spacing_voxels: f64,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub window: Option<WindowLevel>,
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub clip_planes: Vec<ClipPlaneSpec>,
}

fn segment(rest: &[f64]) -> Segment {
    match rest {
        [m, s, ..] => Segment { midpoint: *m, sharpness: *s },
        _ => Segment::LINEAR,
    }
}

fn opacity_point(p: &[f64]) -> Option<OpacityPoint> {
    match p {
        [x, a, rest @ ..] => Some(OpacityPoint { value: *x, alpha: *a, segment: segment(rest) }),
        _ => None,
    }
}

fn segment_tail(s: Segment) -> Vec<f64> {
    if s.is_linear() { vec![] } else { vec![s.midpoint, s.sharpness] }
}

impl TransferSpec {
    /// Checks the point lists' shapes; `Err((field, reason))`.
    pub fn validate(&self) -> Result<(), (&'static str, String)> {
        let check = |field: &'static str, points: &[Vec<f64>], sizes: [usize; 2]| {
            if let Some((i, p)) = points.iter().enumerate().find(|(_, p)| !sizes.contains(&p.len())) {
                return Err((
                    field,
                    format!("point {i} has {} numbers; expected {} or {}", p.len(), sizes[0], sizes[1]),
                ));
            }
            if let Some((i, _)) = points.iter().enumerate().find(|(_, p)| p.iter().any(|v| !v.is_finite())) {
                return Err((field, format!("point {i} is not finite")));
            }
            Ok(())
        };
        check("colour", &self.colour, [4, 6])?;
        check("opacity", &self.opacity, [2, 4])?;
        check("gradient_opacity", &self.gradient_opacity, [2, 4])?;
        if self.opacity.is_empty() {
            return Err(("opacity", "no points".into()));
        }
        Ok(())
    }

    pub fn to_transfer_function(&self) -> TransferFunction {
        let colour = self
            .colour
            .iter()
            .filter_map(|p| match p.as_slice() {
                [x, r, g, b, rest @ ..] => Some(ColourPoint { value: *x, rgb: [*r, *g, *b], segment: segment(rest) }),
                _ => None,
            })
            .collect();
        let opacity = self.opacity.iter().filter_map(|p| opacity_point(p)).collect();
        let gradient = self.gradient_opacity.iter().filter_map(|p| opacity_point(p)).collect();
        TransferFunction::new(colour, opacity).with_gradient_opacity(gradient)
    }

    pub fn from_transfer_function(tf: &TransferFunction) -> TransferSpec {
        let op = |p: &OpacityPoint| [vec![p.value, p.alpha], segment_tail(p.segment)].concat();
        TransferSpec {
            colour: tf
                .colour_points()
                .iter()
                .map(|p| [vec![p.value, p.rgb[0], p.rgb[1], p.rgb[2]], segment_tail(p.segment)].concat())
                .collect(),
            opacity: tf.opacity_points().iter().map(op).collect(),
            gradient_opacity: tf.gradient_opacity_points().iter().map(op).collect(),
        }
    }
}

impl Preset {
    /// Checks the transfer function's points and the clip planes;
    /// `Err((field, reason))`.
    pub fn validate(&self) -> Result<(), (&'static str, String)> {
        self.transfer_function.validate()?;
        let l = &self.light;
        if !(0.0..=180.0).contains(&l.tilt_deg) {
            return Err((
                "light.tilt_deg",
                format!("{}° is outside 0–180° (past 90° the light is behind)", l.tilt_deg),
            ));
        }
        if !(0.0..=89.0).contains(&l.aperture_deg) {
            return Err(("light.aperture_deg", format!("{}° is outside 0–89°", l.aperture_deg)));
        }
        if !l.rotation_deg.is_finite() {
            return Err(("light.rotation_deg", "is not finite".into()));
        }
        if self.clip_planes.len() > MAX_CLIP_PLANES {
            return Err(("clip_planes", format!("{} planes; at most {MAX_CLIP_PLANES}", self.clip_planes.len())));
        }
        for (i, p) in self.clip_planes.iter().enumerate() {
            if p.point_mm.iter().chain(&p.normal).any(|v| !v.is_finite()) {
                return Err(("clip_planes", format!("plane {i} is not finite")));
            }
            if DVec3::from_array(p.normal).length() < 1e-9 {
                return Err(("clip_planes", format!("plane {i} has a zero normal")));
            }
        }
        Ok(())
    }

    pub fn transfer_function(&self) -> TransferFunction {
        self.transfer_function.to_transfer_function()
    }

    /// The rendering mode.
    pub fn mode(&self) -> Mode {
        self.shading.mode
    }

    /// `base` with this preset's mode, shading, light, slice spacing and clip
    /// planes (`min_spacing_mm`: the volume's smallest voxel spacing). The
    /// preset's planes replace `base`'s; its crop box is kept, since a crop is
    /// about one volume's indices, not about a look.
    pub fn apply(&self, base: FrameParams, min_spacing_mm: f64) -> FrameParams {
        let s = &self.shading;
        let (light, falloff) = self.light.to_light();
        let mut clipping = Clipping { crop: base.clipping.crop, ..Default::default() };
        for plane in self.clip_planes.iter().take(MAX_CLIP_PLANES) {
            clipping.push(plane.to_clip_plane());
        }
        FrameParams {
            mode: self.mode(),
            shading: s.phong,
            light,
            falloff,
            slice_spacing_mm: Some(self.slice_spacing_voxels.clamp(0.05, 4.0) * min_spacing_mm),
            gradient_specular: s.gradient_specular,
            clipping,
            ..base
        }
    }

    /// Half the smallest voxel spacing, where a preset does not say.
    fn default_slice_spacing_voxels() -> f64 {
        0.5
    }

    pub fn to_json(&self) -> String {
        serde_json::to_string_pretty(self).expect("a preset serialises")
    }

    /// The look of a frame as a preset: the inverse of [`Preset::apply`]
    /// (the crop box is left out, as `apply` keeps it out).
    pub fn capture(
        name: &str,
        modality: PresetModality,
        tf: &TransferFunction,
        params: &FrameParams,
        min_spacing_mm: f64,
        window: Option<WindowLevel>,
    ) -> Preset {
        let l = &params.light;
        let (tilt_deg, rotation_deg, frame) = match l.frame {
            LightFrame::Camera => (l.tilt_rad.to_degrees(), l.rotation_rad.to_degrees(), LightFrameName::Camera),
            LightFrame::Patient { direction_in_world: d } => {
                // Back to the anterior view's axes (see `LightSpec::to_light`).
                let v = DVec3::new(d.x, d.z, -d.y).normalize();
                (v.z.clamp(-1.0, 1.0).acos().to_degrees(), v.y.atan2(v.x).to_degrees(), LightFrameName::Patient)
            }
        };
        Preset {
            name: name.to_string(),
            modality,
            source: "saved from penumbra's settings".to_string(),
            transfer_function: TransferSpec::from_transfer_function(tf),
            shading: ShadingSpec {
                mode: params.mode,
                phong: params.shading,
                gradient_specular: params.gradient_specular,
            },
            light: LightSpec {
                aperture_deg: l.aperture_rad.to_degrees(),
                tilt_deg,
                rotation_deg: rotation_deg.rem_euclid(360.0),
                frame,
                falloff: params.falloff,
            },
            slice_spacing_voxels: params.slice_spacing_mm.map_or(0.5, |d| d / min_spacing_mm),
            window,
            clip_planes: params.clipping.planes.iter().flatten().map(ClipPlaneSpec::from_clip_plane).collect(),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geometry::{CropBox, CropSpace};

    #[test]
    fn json_round_trip_with_defaults() {
        let json = r#"{"name": "X", "modality": "CT", "source": "test",
            "transfer_function": {"colour": [[0, 1, 0, 0], [100, 0, 0, 1, 0.3, 0.5]], "opacity": [[0, 0], [100, 1]]}}"#;
        let p: Preset = serde_json::from_str(json).unwrap();
        assert_eq!(p.shading.mode, Mode::Mdos);
        assert_eq!(p.light.tilt_deg, 37.0);
        assert_eq!(p.slice_spacing_voxels, 0.5);
        let tf = p.transfer_function();
        assert_eq!(
            tf.colour_points()[1].segment,
            Segment { midpoint: 0.3, sharpness: 0.5 },
            "the segment belongs to the point it starts at"
        );
        assert_eq!(tf.colour_points()[0].value, 0.0);
        let back: Preset = serde_json::from_str(&p.to_json()).unwrap();
        assert_eq!(back, p);
        assert_eq!(TransferSpec::from_transfer_function(&tf).to_transfer_function(), tf);
    }

    #[test]
    fn validation_names_the_field() {
        let spec =
            TransferSpec { colour: vec![vec![0.0, 1.0]], opacity: vec![vec![0.0, 0.0]], gradient_opacity: vec![] };
        let (field, reason) = spec.validate().unwrap_err();
        assert_eq!(field, "colour");
        assert!(reason.contains("point 0 has 2 numbers"));
    }

    #[test]
    fn a_light_beyond_the_sphere_is_refused_naming_the_field() {
        let mut p = crate::preset::builtin()[0].clone();
        p.light.tilt_deg = 150.0;
        p.validate().expect("a back light is a light");
        p.light.tilt_deg = 200.0;
        let (field, reason) = p.validate().unwrap_err();
        assert_eq!(field, "light.tilt_deg");
        assert!(reason.contains("0–180"), "{reason}");
    }

    #[test]
    fn a_captured_frame_applies_back_to_the_same_frame() {
        let tf = crate::transfer::TransferFunction::default_for(
            crate::volume::Modality::Ct,
            crate::volume::ValueRange { min: -1000.0, max: 2000.0 },
        );
        // A front light and a back light (past 90°), kept as they are.
        let lights =
            [30.0, 150.0].into_iter().flat_map(|t| [(LightFrameName::Camera, t), (LightFrameName::Patient, t)]);
        for (frame, tilt_deg) in lights {
            let spec = LightSpec { tilt_deg, rotation_deg: 200.0, frame, ..Default::default() };
            let (light, _) = spec.to_light();
            let mut params =
                FrameParams { light, falloff: Falloff::Gaussian, gradient_specular: true, ..Default::default() };
            params.mode = Mode::Phong;
            params.shading.specular = 0.7;
            params.slice_spacing_mm = Some(0.75);
            params.clipping.push(ClipPlane::new(DVec3::new(1.0, 2.0, 3.0), DVec3::Z));
            let window = Some(WindowLevel { width: 400.0, centre: 40.0 });
            let p = Preset::capture("mine", PresetModality::Ct, &tf, &params, 1.5, window);
            p.validate().expect("valid");
            let (tilt, rotation) = (p.light.tilt_deg, p.light.rotation_deg);
            assert!((tilt - tilt_deg).abs() < 1e-9 && (rotation - 200.0).abs() < 1e-9, "{frame:?} {tilt_deg}°");
            let back = p.apply(FrameParams::default(), 1.5);
            assert_eq!(back.mode, Mode::Phong);
            assert_eq!(back.falloff, Falloff::Gaussian);
            assert!(back.gradient_specular);
            assert_eq!(back.clipping.planes, params.clipping.planes);
            assert!((back.slice_spacing_mm.unwrap() - 0.75).abs() < 1e-12);
            assert!((back.light.tilt_rad - params.light.tilt_rad).abs() < 1e-12);
            assert_eq!(p.transfer_function(), tf);
            assert_eq!(p.window, window);
        }
    }

    #[test]
    fn clip_planes_and_specular_reach_the_frame() {
        let json = r#"{"name": "X", "modality": "US", "source": "test",
            "transfer_function": {"colour": [[0, 1, 1, 1]], "opacity": [[0, 0], [100, 1]]},
            "shading": {"gradient_specular": true},
            "clip_planes": [{"point_mm": [1, 2, 3], "normal": [0, 0, 1], "flip": true}]}"#;
        let p: Preset = serde_json::from_str(json).unwrap();
        p.validate().unwrap();
        let crop = CropBox { min: DVec3::ZERO, max: DVec3::ONE, space: CropSpace::Index };
        let base = FrameParams { clipping: Clipping { crop: Some(crop), ..Default::default() }, ..Default::default() };
        let params = p.apply(base, 1.0);
        assert!(params.gradient_specular);
        let plane = params.clipping.planes[0].unwrap();
        assert_eq!(
            (plane.point_mm, plane.normal, plane.enabled, plane.flip),
            (DVec3::new(1.0, 2.0, 3.0), DVec3::Z, true, true)
        );
        assert!(params.clipping.planes[1].is_none());
        assert_eq!(params.clipping.crop, Some(crop), "the crop box belongs to the volume, not the preset");
        assert_eq!(ClipPlaneSpec::from_clip_plane(&plane), p.clip_planes[0]);

        let mut bad = p.clone();
        bad.clip_planes[0].normal = [0.0; 3];
        assert_eq!(bad.validate().unwrap_err().0, "clip_planes");
        bad.clip_planes = vec![p.clip_planes[0].clone(); MAX_CLIP_PLANES + 1];
        assert!(bad.validate().unwrap_err().1.contains("at most 8"));
    }
}
