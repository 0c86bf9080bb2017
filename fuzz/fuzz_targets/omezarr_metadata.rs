#![no_main]
//! Arbitrary bytes as an OME-Zarr root group's attributes (0.4 or 0.5):
//! parsed or refused with a reason, never a panic; what parses is
//! consistent (one scale and translation per axis, finite and positive).

libfuzzer_sys::fuzz_target!(|data: &[u8]| {
    if let Ok(m) = penumbra::io::omezarr::metadata::parse_json(data) {
        assert!(!m.datasets.is_empty());
        for d in &m.datasets {
            assert_eq!(d.scale.len(), m.axes.len());
            assert_eq!(d.translation.len(), m.axes.len());
            assert!(d.scale.iter().all(|s| s.is_finite() && *s > 0.0));
        }
    }
});
