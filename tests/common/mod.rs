//! Helpers shared by the integration tests.
#![allow(dead_code)]

pub mod dicom_files;
pub mod orthanc;
pub mod render;

use std::path::PathBuf;

/// `../shared/data` relative to the repository root, or `None` (with the
/// reason printed) when it is absent, so tests that need it skip visibly.
pub fn shared_data(test: &str) -> Option<PathBuf> {
    let dir = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../shared/data");
    if dir.join("MANIFEST.md").is_file() {
        Some(dir)
    } else {
        // Written to the stderr handle, not with eprintln!: the test harness
        // captures the macros' output of passing tests, and a skip must show.
        use std::io::Write;
        let _ = writeln!(
            std::io::stderr(),
            "SKIPPED {test}: {} not found (the real-data set is not present on this machine)",
            dir.display()
        );
        None
    }
}

/// The `penumbra` binary built for these tests.
pub fn penumbra() -> std::process::Command {
    std::process::Command::new(env!("CARGO_BIN_EXE_penumbra"))
}

/// Runs `penumbra` with `args`, killing it after `limit` (a hang is a
/// failure too). Returns the exit code (`None` if killed by a signal) and stderr.
pub fn run(args: &[&std::ffi::OsStr], limit: std::time::Duration) -> (Option<i32>, String, String) {
    run_command(penumbra().args(args), limit)
}

pub fn run_command(cmd: &mut std::process::Command, limit: std::time::Duration) -> (Option<i32>, String, String) {
    use std::io::Read;
    let mut child =
        cmd.stdout(std::process::Stdio::piped()).stderr(std::process::Stdio::piped()).spawn().expect("spawn penumbra");
    let start = std::time::Instant::now();
    let status = loop {
        if let Some(status) = child.try_wait().expect("wait") {
            break status;
        }
        if start.elapsed() > limit {
            let _ = child.kill();
            panic!("penumbra {:?} ran past {limit:?}", cmd.get_args().collect::<Vec<_>>());
        }
        std::thread::sleep(std::time::Duration::from_millis(10));
    };
    let mut out = String::new();
    let mut err = String::new();
    child.stdout.take().expect("piped").read_to_string(&mut out).expect("stdout");
    child.stderr.take().expect("piped").read_to_string(&mut err).expect("stderr");
    (status.code(), out, err)
}

/// Rewrites a DICOM file after `edit` changed its data set.
pub fn edit_dicom(path: &std::path::Path, edit: impl FnOnce(&mut dicom_object::DefaultDicomObject)) {
    let mut obj = dicom_object::open_file(path).expect("open written DICOM");
    edit(&mut obj);
    obj.write_to_file(path).expect("rewrite DICOM");
}

/// Puts a Decimal String element.
pub fn put_ds(obj: &mut dicom_object::DefaultDicomObject, tag: dicom_core::Tag, values: &[f64]) {
    use dicom_core::value::PrimitiveValue;
    let strs: dicom_core::value::C<String> = values.iter().map(|v| v.to_string()).collect();
    obj.put(dicom_core::DataElement::new(tag, dicom_core::VR::DS, PrimitiveValue::Strs(strs)));
}

/// An external program a test needs (dcmtk's codecs to compare against,
/// Xvfb for a window), or `None` with SKIPPED printed when it is not
/// installed. CI installs them and sets PENUMBRA_REQUIRE_TOOLS=1, which
/// turns the skip into a failure.
pub fn tool(name: &str, test: &str) -> Option<PathBuf> {
    let found = std::env::var_os("PATH")
        .into_iter()
        .flat_map(|p| std::env::split_paths(&p).collect::<Vec<_>>())
        .map(|dir| dir.join(name))
        .find(|p| p.is_file());
    if found.is_none() {
        assert!(
            std::env::var_os("PENUMBRA_REQUIRE_TOOLS").is_none(),
            "{test}: {name} is not installed, and PENUMBRA_REQUIRE_TOOLS is set (see .ci/run for the packages)"
        );
        use std::io::Write;
        let _ =
            writeln!(std::io::stderr(), "SKIPPED {test}: {name} not found on PATH (.ci/run lists the Debian packages)");
    }
    found
}

/// Runs an external tool, which must succeed.
pub fn run_tool(tool: &std::path::Path, args: &[&std::ffi::OsStr]) {
    let out = std::process::Command::new(tool).args(args).output().expect("run tool");
    assert!(out.status.success(), "{} {args:?}: {}", tool.display(), String::from_utf8_lossy(&out.stderr));
}

/// The 4D test volume: x, y, z, t.
pub const DIMS_4D: [i16; 4] = [8, 6, 4, 3];

/// A little-endian int16 NIfTI-1 file of `DIMS_4D` (x, y, z, t), 2 mm voxels,
/// time points 0.5 s apart; voxel values 100·t + x, so each time point differs.
pub fn write_4d_nifti(path: &std::path::Path) {
    let mut b = vec![0u8; 352];
    let put_i16 = |b: &mut Vec<u8>, o: usize, v: i16| b[o..o + 2].copy_from_slice(&v.to_le_bytes());
    let put_f32 = |b: &mut Vec<u8>, o: usize, v: f32| b[o..o + 4].copy_from_slice(&v.to_le_bytes());
    b[0..4].copy_from_slice(&348i32.to_le_bytes());
    put_i16(&mut b, 40, 4);
    for (i, d) in DIMS_4D.iter().enumerate() {
        put_i16(&mut b, 42 + 2 * i, *d);
    }
    put_i16(&mut b, 70, 4); // int16
    put_i16(&mut b, 72, 16);
    for (i, p) in [1.0f32, 2.0, 2.0, 2.0, 0.5].iter().enumerate() {
        put_f32(&mut b, 76 + 4 * i, *p);
    }
    put_f32(&mut b, 108, 352.0);
    b[123] = 2 | 8; // mm and seconds
    put_i16(&mut b, 252, 1); // a qform: no rotation, at the origin
    b[344..348].copy_from_slice(b"n+1\0");
    let [nx, ny, nz, nt] = DIMS_4D.map(|d| d as usize);
    for t in 0..nt {
        for _ in 0..ny * nz {
            for x in 0..nx {
                b.extend_from_slice(&((100 * t + x) as i16).to_le_bytes());
            }
        }
    }
    std::fs::write(path, b).unwrap();
}
