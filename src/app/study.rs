//! The open study: the volume and everything the user set up to look at
//! it — the transfer function, the frame parameters (camera, light,
//! clipping), the window, the crosshair, the oblique plane, a measurement.

use super::link::SliceColouringKey;
use crate::frame::FrameParams;
use crate::mpr::{LinkedCursor, Orientation, SliceColouring};
use crate::preset::{Preset, PresetModality};
use crate::transfer::{TransferFunction, WindowLevel};
use crate::volume::{Histogram, Modality, Volume};
use std::sync::Arc;

/// The plane of each slice view (the third turns oblique on request).
const MPR: [Orientation; 3] = [Orientation::Axial, Orientation::Coronal, Orientation::Sagittal];

pub struct Study {
    pub volume: Option<Arc<Volume>>,
    /// The store of a volume loaded at a coarser level, for full-resolution slices.
    pub finer: Option<Arc<crate::io::omezarr::CachedStore>>,
    /// Where the volume came from, as the user sees it.
    pub label: String,
    pub histogram: Option<Histogram>,
    pub tf: TransferFunction,
    /// Counts changes of `tf` (slice textures in its colours follow it).
    pub tf_version: u64,
    pub params: FrameParams,
    /// The preset last applied or saved ("" for none).
    pub preset_name: String,
    pub window: WindowLevel,
    pub cursor: LinkedCursor,
    /// The normal of the oblique view that replaces the sagittal one, if on.
    pub oblique: Option<glam::DVec3>,
    /// Two points picked with shift-click, for a distance.
    pub measure: Vec<glam::DVec3>,
}

impl Default for Study {
    fn default() -> Study {
        Study {
            volume: None,
            finer: None,
            label: String::new(),
            histogram: None,
            tf: TransferFunction::default_for(Modality::Ct, crate::volume::ValueRange { min: -1000.0, max: 1000.0 }),
            tf_version: 0,
            params: FrameParams::default(),
            preset_name: String::new(),
            window: WindowLevel { width: 400.0, centre: 40.0 },
            cursor: LinkedCursor { point_mm: glam::DVec3::ZERO },
            oblique: None,
            measure: Vec::new(),
        }
    }
}

impl Study {
    /// The finest voxel spacing (1 mm without a volume): the unit of slice spacing.
    pub fn min_spacing_mm(&self) -> f64 {
        self.volume.as_ref().map_or(1.0, |v| v.spacing_mm().min_element())
    }

    /// The plane slice view `view` (0 axial, 1 coronal, 2 sagittal or oblique) shows.
    pub fn orientation(&self, view: usize) -> Orientation {
        match (view, self.oblique) {
            (2, Some(normal)) => Orientation::Oblique { normal },
            _ => MPR[view.min(2)],
        }
    }

    /// How the slices are coloured: by the window, or (`transfer_colours`)
    /// in the transfer function's colours.
    pub fn colouring(&self, transfer_colours: bool) -> SliceColouring {
        match &self.volume {
            Some(v) if transfer_colours => SliceColouring::transfer(&self.tf, v.value_range()),
            _ => SliceColouring::Window(self.window),
        }
    }

    pub(super) fn colouring_key(&self, transfer_colours: bool) -> SliceColouringKey {
        if transfer_colours {
            SliceColouringKey::Transfer(self.tf_version)
        } else {
            SliceColouringKey::Window(self.window)
        }
    }

    /// The current look as a preset named `name` (none without a volume).
    pub fn capture(&self, name: &str) -> Option<Preset> {
        let v = self.volume.as_ref()?;
        let modality = PresetModality::for_volume(v.modality());
        Some(Preset::capture(name, modality, &self.tf, &self.params, v.spacing_mm().min_element(), Some(self.window)))
    }

    /// The camera a volume opens with: a three-quarter view from the
    /// front, where depth reads better than head-on.
    pub fn start_camera() -> crate::geometry::Camera {
        crate::geometry::Camera {
            azimuth_rad: 25f64.to_radians(),
            elevation_rad: 20f64.to_radians(),
            zoom: 1.2,
            ..Default::default()
        }
    }
}
