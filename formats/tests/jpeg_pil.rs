//! JPEG files decode to exactly the pixels PIL gives (the official code's and transformers'
//! reader): the SHA-256 of each file's RGB bytes against `tests/data/jpeg/pil_rgb.sha256`.
#![cfg(feature = "libjpeg")]

use std::path::{Path, PathBuf};

use sha2::{Digest, Sha256};

/// This checkout's `formats` folder ([`data::repo_root`]: found at run time, so that a build
/// reused from another checkout reads this one's files).
fn manifest_dir() -> PathBuf {
    data::repo_root().join("formats")
}

/// The files of the manifest: (path, width x height, SHA-256 of PIL's RGB bytes); `None` for
/// a shared one when the shared folder is missing and skips are allowed
/// ([`testkit::shared_for_test`]).
fn cases() -> Vec<(Option<PathBuf>, String, String)> {
    let list = std::fs::read_to_string(manifest_dir().join("tests/data/jpeg/pil_rgb.sha256"))
        .expect("the manifest");
    list.lines()
        .map(|line| {
            let mut parts = line.split_whitespace();
            let (sha, size, file) = (
                parts.next().unwrap().to_string(),
                parts.next().unwrap().to_string(),
                parts.next().unwrap(),
            );
            let path = if let Some(rel) = file.strip_prefix("shared:") {
                testkit::shared_for_test(rel)
            } else if let Some(rel) = file.strip_prefix("repo:") {
                Some(manifest_dir().join("..").join(rel))
            } else {
                Some(manifest_dir().join(file))
            };
            (path, size, sha)
        })
        .collect()
}

fn rgb_sha(path: &Path) -> (String, String) {
    let img = formats::image_io::open_rgb(path).unwrap();
    let size = format!("{}x{}", img.width(), img.height());
    (format!("{:x}", Sha256::digest(img.as_raw())), size)
}

#[test]
fn every_jpeg_decodes_to_pils_pixels() {
    let mut checked = 0;
    for (path, size, sha) in cases() {
        let Some(path) = path else { continue };
        assert_eq!(rgb_sha(&path), (sha, size), "{}", path.display());
        checked += 1;
    }
    assert!(checked >= 7, "only {checked} files checked");
}

#[test]
fn greyscale_stays_one_channel() {
    let grey = manifest_dir().join("tests/data/jpeg/grey.jpg");
    assert!(matches!(
        formats::image_io::open(&grey).unwrap(),
        image::DynamicImage::ImageLuma8(_)
    ));
}

#[test]
fn a_damaged_jpeg_is_an_error_naming_the_file() {
    let dir = tempfile::tempdir().unwrap();
    let mut bytes = std::fs::read(manifest_dir().join("tests/data/jpeg/422.jpg")).unwrap();
    // Garble the Huffman tables and the start of the scan; the end-of-image marker stays.
    let dht = bytes.windows(2).position(|w| w == [0xFF, 0xC4]).unwrap();
    for b in &mut bytes[dht + 4..dht + 40] {
        *b = 0xFF;
    }
    let bad = dir.path().join("bad.jpg");
    std::fs::write(&bad, &bytes).unwrap();
    let e = formats::image_io::open(&bad).unwrap_err().to_string();
    assert!(e.contains("bad.jpg"), "{e}");
    assert!(!e.contains('\n'), "{e}");
}
