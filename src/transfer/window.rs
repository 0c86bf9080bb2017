//! Window/level: the grey mapping of the slice views.

/// A window of `width` physical units around `centre` (level).
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct WindowLevel {
    pub width: f64,
    pub centre: f64,
}

impl WindowLevel {
    /// Grey in [0, 1]: 0 at centre − width/2, 1 at centre + width/2.
    pub fn grey(&self, value: f64) -> f64 {
        let w = self.width.max(1e-9);
        ((value - (self.centre - w / 2.0)) / w).clamp(0.0, 1.0)
    }
}

/// The standard CT windows (width / level, HU).
pub const CT_WINDOWS: [(&str, WindowLevel); 8] = [
    ("brain", WindowLevel { width: 80.0, centre: 40.0 }),
    ("subdural", WindowLevel { width: 200.0, centre: 75.0 }),
    ("stroke", WindowLevel { width: 40.0, centre: 40.0 }),
    ("lung", WindowLevel { width: 1500.0, centre: -600.0 }),
    ("mediastinum", WindowLevel { width: 350.0, centre: 50.0 }),
    ("soft tissue", WindowLevel { width: 400.0, centre: 40.0 }),
    ("liver", WindowLevel { width: 150.0, centre: 30.0 }),
    ("bone", WindowLevel { width: 1800.0, centre: 400.0 }),
];

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn grey_ramps_across_the_window() {
        let w = CT_WINDOWS.iter().find(|(n, _)| *n == "brain").unwrap().1;
        assert_eq!(w.grey(0.0), 0.0);
        assert_eq!(w.grey(40.0), 0.5);
        assert_eq!(w.grey(80.0), 1.0);
        assert_eq!(w.grey(-1000.0), 0.0);
    }
}
