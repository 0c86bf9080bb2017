//! Multiplanar reconstruction: axial, coronal, sagittal and oblique slices
//! in patient space, thin or as slabs, with orientation letters, value
//! readout and burnt-in annotations. Pure and egui-free; the GPU reslice
//! pass lives in `render` and walks the same [`ReslicePlan`].

mod colour;
mod cursor;
mod overlay;
mod plane;
mod reslice;

pub use colour::{CLIPPED_DIMMING, SliceColouring, colourize, default_window};
pub use cursor::{LinkedCursor, distance_mm, plane_outline};
pub use overlay::{annotate, scale_bar_mm};
pub use plane::{
    EdgeLetters, Orientation, SliceGeometry, box_corners, direction_letters, nearest_index_axis, plane_region,
    slice_step_mm,
};
pub use reslice::{
    Coverage, MAX_SLAB_SAMPLES, ReslicePlan, ResliceRequest, Slab, SlabMode, SliceValues, reslice, value_at,
};
