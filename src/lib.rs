//! penumbra: a CT and 3D ultrasound volume viewer with multidirectional
//! occlusion shading. The library holds everything but the binary's
//! argument parsing; data flows `io` → `volume` → (renderers).

#[cfg(feature = "viewer")]
pub mod app;
pub mod bench;
pub mod frame;
pub mod geometry;
pub mod io;
pub mod movie;
pub mod mpr;
pub mod oracle;
pub mod panics;
pub mod phantom;
pub mod preset;
pub mod reference;
pub mod render;
pub mod shading;
pub mod transfer;
pub mod validate;
pub mod volume;
