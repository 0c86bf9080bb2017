//! MDOS against the oracle of its optical model (`penumbra validate`): the
//! shadow scene drawn by the CPU renderer and by [`crate::oracle`] under
//! the same view and light, and the differences of their images and of
//! the sphere's shadow on the plate.

use crate::frame::{FrameParams, FramePlan, Mode};
use crate::geometry::Camera;
use crate::oracle::{self, ConeLight, Quality, measure};
use crate::phantom::ShadowScene;
use crate::transfer::{ColourPoint, OpacityPoint, TransferFunction};
use crate::volume::Volume;
use glam::DVec2;
use serde::Serialize;

/// One light of the sweep, in degrees.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct Case {
    pub aperture_deg: f64,
    pub tilt_deg: f64,
    pub rotation_deg: f64,
}

/// The lights `penumbra validate` sweeps: three apertures by three tilts,
/// the shadow thrown towards the plate's centre.
pub fn sweep() -> Vec<Case> {
    let mut cases = Vec::new();
    for aperture_deg in [5.0, 20.0, 40.0] {
        for tilt_deg in [15.0, 30.0, 45.0] {
            cases.push(Case { aperture_deg, tilt_deg, rotation_deg: 225.0 });
        }
    }
    cases
}

/// The sphere's height over the plate: the shadow scene's own (its centre
/// 44 mm above the plate's top), or a smaller sphere nearer the plate
/// (24 mm), whose wide penumbrae still fit on the plate.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum Height {
    High,
    Low,
}

impl Height {
    pub const ALL: [Height; 2] = [Height::High, Height::Low];

    pub fn name(self) -> &'static str {
        match self {
            Height::High => "high",
            Height::Low => "low",
        }
    }

    fn scene(self) -> ShadowScene {
        let s = ShadowScene { rod_radius_mm: 0.0, ..Default::default() };
        match self {
            Height::High => s,
            Height::Low => {
                ShadowScene { sphere_centre_mm: glam::DVec3::new(-8.0, -8.0, -8.0), sphere_radius_mm: 12.0, ..s }
            }
        }
    }
}

/// One row of the error table.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct CaseResult {
    pub phantom: String,
    pub aperture_deg: f64,
    pub tilt_deg: f64,
    pub rotation_deg: f64,
    /// Image difference, 8-bit levels, over the pixels either image covers.
    pub mean_abs_levels: f64,
    pub p99_abs_levels: f64,
    /// The shadow alone: mean |Δ| of the darkening (1 − shaded / unshaded,
    /// each renderer against its own image without the sphere) on the
    /// plate, in percent.
    pub mean_darkening_error_pct: f64,
    /// Distance between the two shadows' centroids.
    pub offset_error_px: Option<f64>,
    /// MDOS's penumbra (80→20 %) minus the oracle's.
    pub edge_width_error_px: Option<f64>,
    pub edge_width_px: Option<f64>,
    pub reference_edge_width_px: Option<f64>,
    /// Shadow offset from the sphere's centre on screen, both.
    pub offset_px: Option<f64>,
    pub reference_offset_px: Option<f64>,
}

/// The scene's settings: its voxels per axis, the image size, what else
/// the frames share.
#[derive(Clone, Copy, Debug)]
pub struct Setup {
    pub height: Height,
    pub voxels: usize,
    pub pixels: u32,
    /// Slice spacing as a share of the voxel spacing (the renderer's default: 0.5).
    pub spacing_of_voxel: f64,
    pub quality: Quality,
    /// Where the scene is seen from: by default from superior, zoomed 1.6.
    pub camera: Camera,
}

/// Looking down on the plate from superior, the scene filling the view.
pub fn top_camera() -> Camera {
    Camera { elevation_rad: std::f64::consts::FRAC_PI_2, zoom: 1.6, ..Default::default() }
}

impl Default for Setup {
    fn default() -> Self {
        Setup {
            height: Height::High,
            voxels: 64,
            pixels: 160,
            spacing_of_voxel: 0.5,
            quality: Quality::default(),
            camera: top_camera(),
        }
    }
}

/// White bone, nothing else: colour is constant, so light is all that varies.
pub fn white_bone() -> TransferFunction {
    TransferFunction::new(
        vec![ColourPoint::new(-1000.0, [1.0; 3]), ColourPoint::new(2000.0, [1.0; 3])],
        vec![OpacityPoint::new(500.0, 0.0), OpacityPoint::new(900.0, 1.0)],
    )
}

/// The scene with only the sphere (no rod), and without the sphere.
pub fn scenes(height: Height, voxels: usize) -> (ShadowScene, Volume, Volume) {
    let s = height.scene();
    let plain = ShadowScene { sphere_radius_mm: 0.0, ..s };
    (s, s.generate([voxels; 3]), plain.generate([voxels; 3]))
}

/// The frame of a case: seen from the setup's camera, MDOS.
pub fn params(setup: &Setup, case: &Case, volume: &Volume) -> FrameParams {
    let mut p = FrameParams {
        width: setup.pixels,
        height: setup.pixels,
        camera: setup.camera,
        mode: Mode::Mdos,
        slice_spacing_mm: Some(setup.spacing_of_voxel * volume.spacing_mm().min_element()),
        ..Default::default()
    };
    p.light.aperture_rad = case.aperture_deg.to_radians();
    p.light.tilt_rad = case.tilt_deg.to_radians();
    p.light.rotation_rad = case.rotation_deg.to_radians();
    p
}

/// The four images of a case: MDOS and the oracle, with and without the sphere.
pub struct Images {
    pub mdos: image::RgbaImage,
    pub mdos_plain: image::RgbaImage,
    pub oracle: image::RgbaImage,
    pub oracle_plain: image::RgbaImage,
    /// The sphere's centre and radius on screen.
    pub sphere_px: (DVec2, f64),
    /// Unit vector across the shadow (pixels, y down).
    pub across: DVec2,
}

pub fn images(setup: &Setup, case: &Case) -> Images {
    let (scene, volume, plain) = scenes(setup.height, setup.voxels);
    let tf = white_bone();
    let p = params(setup, case, &volume);
    let plan = FramePlan::for_volume(&volume, &p);
    let light = ConeLight::in_view(
        &plan.view,
        case.tilt_deg.to_radians(),
        case.rotation_deg.to_radians(),
        case.aperture_deg.to_radians(),
        p.falloff,
    );
    let draw_oracle = |v: &Volume| oracle::render(v, &tf, &plan.view, &light, p.background, &setup.quality);
    let sphere = plan.view.view_from_world.transform_point3(scene.sphere_centre_mm);
    let centre = plan.view.pixel_of(sphere);
    let radius = scene.sphere_radius_mm * plan.view.pixels_per_mm(-sphere.z);
    let r = case.rotation_deg.to_radians();
    Images {
        mdos: crate::reference::render(&volume, &tf, &plan),
        mdos_plain: crate::reference::render(&plain, &tf, &FramePlan::for_volume(&plain, &p)),
        oracle: draw_oracle(&volume),
        oracle_plain: draw_oracle(&plain),
        sphere_px: (centre, radius),
        across: DVec2::new(r.sin(), r.cos()),
    }
}

/// The shadow in a pair of images, excluding the sphere's disc (+3 px).
pub fn shadow_of(shaded: &image::RgbaImage, plain: &image::RgbaImage, images: &Images) -> Option<measure::Shadow> {
    let (c, r) = images.sphere_px;
    measure::Shadow::measure(&measure::Darkening::of(shaded, plain, (c, r + 3.0)), images.across)
}

pub fn run_case(setup: &Setup, case: &Case) -> CaseResult {
    compare(setup, case, &images(setup, case))
}

/// The error table's row for a case's images.
pub fn compare(setup: &Setup, case: &Case, im: &Images) -> CaseResult {
    let background = image_background(&crate::frame::FrameParams::default());
    let (mean, p99) = measure::mean_and_quantile(&measure::level_errors(&im.mdos, &im.oracle, background), 0.99);
    let (c, r) = im.sphere_px;
    let ours = measure::Darkening::of(&im.mdos, &im.mdos_plain, (c, r + 3.0));
    let theirs = measure::Darkening::of(&im.oracle, &im.oracle_plain, (c, r + 3.0));
    let darkening_error = ours.mean_abs_difference(&theirs) * 100.0;
    let mdos = shadow_of(&im.mdos, &im.mdos_plain, im);
    let reference = shadow_of(&im.oracle, &im.oracle_plain, im);
    let offset = |s: &Option<measure::Shadow>| s.map(|s| (s.centroid_px - im.sphere_px.0).length());
    let both = mdos.zip(reference);
    CaseResult {
        phantom: format!("shadow-scene-{}-{}", setup.height.name(), setup.voxels),
        aperture_deg: case.aperture_deg,
        tilt_deg: case.tilt_deg,
        rotation_deg: case.rotation_deg,
        mean_abs_levels: mean,
        p99_abs_levels: p99,
        mean_darkening_error_pct: darkening_error,
        offset_error_px: both.map(|(a, b)| (a.centroid_px - b.centroid_px).length()),
        edge_width_error_px: both.map(|(a, b)| a.edge_width_px - b.edge_width_px),
        edge_width_px: mdos.map(|s| s.edge_width_px),
        reference_edge_width_px: reference.map(|s| s.edge_width_px),
        offset_px: offset(&mdos),
        reference_offset_px: offset(&reference),
    }
}

/// The background as the images show it where nothing is drawn.
fn image_background(p: &FrameParams) -> [u8; 4] {
    let q = |v: f32| (v.clamp(0.0, 1.0) * 255.0).round() as u8;
    let [r, g, b, a] = p.background;
    [q(r), q(g), q(b), q(a)]
}
