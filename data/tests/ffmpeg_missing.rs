//! Without ffmpeg, reading or writing a video is a clear error that says how to install it.
//! (Its own test binary: it changes the environment of the process.)

#[test]
fn a_missing_ffmpeg_says_how_to_install_it() {
    // SAFETY: the only test of this binary; no other thread reads the environment.
    unsafe {
        std::env::set_var("SLR_FFPROBE", "/nonexistent/ffprobe");
        std::env::set_var("SLR_FFMPEG", "/nonexistent/ffmpeg");
    }
    let tmp = tempfile::tempdir().unwrap();
    let video = tmp.path().join("a.mp4");
    std::fs::write(&video, b"not really").unwrap();
    let e = data::Video::open(&video).unwrap_err().to_string();
    assert!(
        e.contains("ffprobe not found") && e.contains("apt-get install ffmpeg"),
        "{e}"
    );
    let e = data::VideoWriter::create(&tmp.path().join("b.mp4"), 8, 8, 30.0)
        .err()
        .unwrap()
        .to_string();
    assert!(
        e.contains("ffmpeg not found") && e.contains("install"),
        "{e}"
    );
}
