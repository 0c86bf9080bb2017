//! Panics inside code penumbra does not control, turned into errors: a
//! codec that indexes past its buffer on a corrupt file, wgpu treating a lost
//! device as fatal. The file (or the GPU) fails; the viewer does not.

thread_local! {
    /// Set while `quietly` runs: a panic is reported as an error instead.
    static QUIET: std::cell::Cell<bool> = const { std::cell::Cell::new(false) };
}

/// Runs `f`, turning a panic into `Err` with its message, without the panic
/// hook's printout (the caller's error says what failed); other threads'
/// panics print as before.
pub fn quietly<R>(f: impl FnOnce() -> R) -> Result<R, String> {
    static HOOK: std::sync::Once = std::sync::Once::new();
    HOOK.call_once(|| {
        let previous = std::panic::take_hook();
        std::panic::set_hook(Box::new(move |info| {
            if !QUIET.with(|q| q.get()) {
                previous(info);
            }
        }));
    });
    let was = QUIET.with(|q| q.replace(true));
    let result = std::panic::catch_unwind(std::panic::AssertUnwindSafe(f));
    QUIET.with(|q| q.set(was));
    result.map_err(|payload| {
        payload
            .downcast_ref::<&str>()
            .map(|s| s.to_string())
            .or_else(|| payload.downcast_ref::<String>().cloned())
            .unwrap_or_else(|| "unknown failure".into())
    })
}

#[cfg(test)]
mod tests {
    #[test]
    fn a_panic_becomes_its_message() {
        assert_eq!(super::quietly(|| 7), Ok(7));
        assert_eq!(super::quietly(|| -> u8 { panic!("index 9 past 8") }), Err("index 9 past 8".to_string()));
        let n = 3;
        assert_eq!(super::quietly(move || -> u8 { panic!("{n} of 2") }), Err("3 of 2".to_string()));
    }
}
