//! Presets: a named look — transfer function, shading, MDOS light, slice
//! spacing, window/level — with the source of its numbers. Stored as
//! human-editable JSON: built-ins in `presets/` (embedded at compile time),
//! user presets in the configuration folder. Importers read 3D Slicer's and
//! ParaView's files; exporters write penumbra and ParaView JSON.

mod builtin;
mod error;
mod import;
mod model;
mod paraview;
mod slicer;
mod store;

pub use builtin::builtin;
pub use error::PresetError;
pub use import::{ImportFormat, import_file};
pub use model::{ClipPlaneSpec, LightFrameName, LightSpec, Preset, PresetModality, ShadingSpec};
pub use paraview::to_paraview_json;
pub use store::{PresetStore, find, slug, store_at};
