//! `penumbra movie`: turntables and light sweeps as animated GIF and PNG,
//! frames of exactly the size asked, refusals that name the problem.

mod common;

use image::AnimationDecoder;
use std::ffi::OsStr;
use std::path::Path;
use std::time::Duration;

fn movie(out: &Path, motion: &[&str]) -> (Option<i32>, String) {
    let mut args: Vec<&OsStr> = ["movie", "--phantom", "shadow-scene", "--phantom-size", "24", "--size", "48x32"]
        .iter()
        .map(OsStr::new)
        .collect();
    args.extend(motion.iter().map(OsStr::new));
    args.extend([OsStr::new("--backend"), OsStr::new("cpu"), OsStr::new("-o"), out.as_os_str()]);
    let (code, _, err) = common::run(&args, Duration::from_secs(120));
    (code, err)
}

#[test]
fn a_turntable_gif_has_every_frame_at_the_size_asked() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("turn.gif");
    let (code, err) = movie(&out, &["--turntable", "4", "--fps", "8"]);
    assert_eq!(code, Some(0), "{err}");
    let decoder = image::codecs::gif::GifDecoder::new(std::io::BufReader::new(std::fs::File::open(&out).unwrap()));
    let frames = decoder.unwrap().into_frames().collect_frames().unwrap();
    assert_eq!(frames.len(), 4);
    for f in &frames {
        assert_eq!(f.buffer().dimensions(), (48, 32));
        // GIF counts delays in hundredths of a second: 125 ms is 120 or 130.
        let (numer, denom) = f.delay().numer_denom_ms();
        assert!((numer as f64 / denom as f64 - 125.0).abs() <= 5.0, "{numer}/{denom} ms");
    }
    // A quarter turn shows another side: the frames differ.
    assert_ne!(frames[0].buffer(), frames[1].buffer());
}

#[test]
fn a_light_sweep_apng_turns_the_light_and_loops() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("sweep.png");
    let (code, err) = movie(&out, &["--light-sweep", "3"]);
    assert_eq!(code, Some(0), "{err}");
    let decoder = png::Decoder::new(std::io::BufReader::new(std::fs::File::open(&out).unwrap()));
    let mut reader = decoder.read_info().unwrap();
    let control = reader.info().animation_control.expect("an animated PNG");
    assert_eq!((control.num_frames, control.num_plays), (3, 0), "three frames, looping");
    let mut frames = Vec::new();
    for _ in 0..3 {
        let mut buf = vec![0; reader.output_buffer_size().unwrap()];
        let info = reader.next_frame(&mut buf).unwrap();
        assert_eq!((info.width, info.height), (48, 32));
        frames.push(buf);
    }
    assert_ne!(frames[0], frames[1], "the shadows move with the light");
}

#[test]
fn bad_movies_are_refused_before_any_work_and_nothing_is_replaced() {
    let dir = tempfile::tempdir().unwrap();
    let mp4 = dir.path().join("a.mp4");
    let (code, err) = movie(&mp4, &["--turntable", "4"]);
    assert_ne!(code, Some(0));
    assert!(err.contains("a.mp4") && err.contains(".gif or .png"), "{err}");
    assert!(!mp4.exists());
    let kept = dir.path().join("kept.gif");
    std::fs::write(&kept, b"mine").unwrap();
    let (code, err) = movie(&kept, &["--turntable", "4"]);
    assert_ne!(code, Some(0));
    assert!(err.contains("already exists") && err.contains("--force"), "{err}");
    assert_eq!(std::fs::read(&kept).unwrap(), b"mine");
    let (code, err) = movie(&dir.path().join("b.gif"), &[]);
    assert_eq!(code, Some(2), "a motion is required: {err}");
    assert!(err.contains("--turntable") && err.contains("--light-sweep"), "{err}");
    let (code, err) = movie(&dir.path().join("c.gif"), &["--turntable", "1"]);
    assert_eq!(code, Some(2), "{err}");
}
