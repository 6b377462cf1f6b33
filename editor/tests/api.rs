//! The editor's JSON API against a server on an ephemeral port: every endpoint, every bad
//! input, files only inside the output folder, and the server still serving afterwards.

use std::path::{Path, PathBuf};
use std::time::Duration;

use base64::Engine;
use serde_json::{Value, json};

fn example(name: &str) -> PathBuf {
    data::repo_root().join("examples").join(name)
}

fn server(out: &Path) -> editor::Server {
    editor::Server::start(&editor::EditorConfig {
        image: example("chenonceau.jpg"),
        out_dir: out.to_path_buf(),
        checkpoint: None,
        addr: "127.0.0.1:0".parse().unwrap(),
        device: burn::prelude::Device::flex(),
        depth: None,
        translation: None,
    })
    .unwrap()
}

fn agent() -> ureq::Agent {
    ureq::Agent::config_builder()
        .http_status_as_error(false)
        .timeout_global(Some(Duration::from_secs(120)))
        .build()
        .into()
}

fn post(url: &str, body: &Value) -> (u16, Value) {
    let mut r = agent().post(url).send_json(body).unwrap();
    (
        r.status().as_u16(),
        r.body_mut().read_json().unwrap_or(Value::Null),
    )
}

fn get(url: &str) -> (u16, Value) {
    let mut r = agent().get(url).call().unwrap();
    (
        r.status().as_u16(),
        r.body_mut().read_json().unwrap_or(Value::Null),
    )
}

fn png_b64(img: &image::DynamicImage) -> String {
    let mut bytes = Vec::new();
    img.write_to(
        &mut std::io::Cursor::new(&mut bytes),
        image::ImageFormat::Png,
    )
    .unwrap();
    format!(
        "data:image/png;base64,{}",
        base64::engine::general_purpose::STANDARD.encode(bytes)
    )
}

fn scene() -> Value {
    let mask = image::open(example("chenonceau_mask.png")).unwrap();
    let hints: Value =
        serde_json::from_str(&std::fs::read_to_string(example("chenonceau_hints.json")).unwrap())
            .unwrap();
    json!({ "mask": png_b64(&mask), "hints": hints["hints"], "obstacles": [{"kind": "disc", "x": 520.0, "y": 640.0, "r": 20.0}], "sim": "surface", "steps": 20 })
}

fn wait(base: &str, job: u64) -> Value {
    for _ in 0..1200 {
        let (_, j) = get(&format!("{base}api/jobs/{job}"));
        if j["state"] != "running" {
            return j;
        }
        std::thread::sleep(Duration::from_millis(100));
    }
    panic!("job {job} did not finish");
}

#[test]
fn endpoints_work_and_files_stay_in_the_output_folder() {
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("out");
    let s = server(&out);
    let base = s.url();
    let page = agent()
        .get(&base)
        .call()
        .unwrap()
        .body_mut()
        .read_to_string()
        .unwrap();
    assert!(
        page.contains("slr edit") && !page.contains("http://") && !page.contains("https://"),
        "the page must not load anything from the network"
    );
    let (code, info) = get(&format!("{base}api/info"));
    assert_eq!(
        (code, info["width"].as_u64(), info["height"].as_u64()),
        (200, Some(1024), Some(768))
    );
    let photo = agent()
        .get(&format!("{base}api/photo"))
        .call()
        .unwrap()
        .body_mut()
        .read_to_vec()
        .unwrap();
    assert_eq!(image::load_from_memory(&photo).unwrap().width(), 1024);
    let (code, m) = post(&format!("{base}api/motion"), &scene());
    assert_eq!(code, 200, "{m}");
    assert!(
        m["viz"]
            .as_str()
            .unwrap()
            .starts_with("data:image/png;base64,")
            && m["mean_speed"].as_f64().unwrap() > 0.1
    );
    let mut req = scene();
    req["size"] = json!(128);
    req["frames"] = json!(6);
    let (code, p) = post(&format!("{base}api/preview"), &req);
    assert_eq!(code, 200, "{p}");
    let j = wait(&base, p["job"].as_u64().unwrap());
    assert_eq!(j["state"], "done", "{j}");
    assert_eq!(j["frames"], 6);
    let f = agent()
        .get(&format!("{base}api/jobs/{}/frames/5", p["job"]))
        .call()
        .unwrap()
        .body_mut()
        .read_to_vec()
        .unwrap();
    assert_eq!(image::load_from_memory(&f).unwrap().width(), 128);
    let mut req = scene();
    req["name"] = json!("river");
    req["format"] = json!("gif");
    req["frames"] = json!(3);
    let (code, e) = post(&format!("{base}api/export"), &req);
    assert_eq!(code, 200, "{e}");
    let j = wait(&base, e["job"].as_u64().unwrap());
    assert_eq!(j["state"], "done", "{j}");
    // Each export has its own folder, named after it.
    let folders: Vec<String> = std::fs::read_dir(&out)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    assert_eq!(folders, ["river"]);
    let mut files: Vec<String> = std::fs::read_dir(out.join("river"))
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    files.sort();
    assert_eq!(
        files,
        [
            "hints.json",
            "mask.png",
            "motion.flo",
            "obstacles.png",
            "river.gif"
        ]
    );
    let mut listed: Vec<String> = j["files"]
        .as_array()
        .unwrap()
        .iter()
        .map(|f| f.as_str().unwrap().to_string())
        .collect();
    listed.sort();
    assert_eq!(
        listed,
        files
            .iter()
            .map(|f| format!("river/{f}"))
            .collect::<Vec<_>>()
    );
    let out = out.join("river");
    let outside: Vec<_> = std::fs::read_dir(tmp.path())
        .unwrap()
        .map(|e| e.unwrap().file_name())
        .collect();
    assert_eq!(
        outside.len(),
        1,
        "nothing is written beside the output folder: {outside:?}"
    );
    assert_eq!(
        sim::read_flow(&out.join("motion.flo")).unwrap().width(),
        1024
    );
    let hints = sim::Hints::load(&out.join("hints.json")).unwrap();
    assert_eq!(hints.hints.len(), 6);
}

#[test]
fn bad_requests_are_400_and_the_server_keeps_serving() {
    let tmp = tempfile::tempdir().unwrap();
    let s = server(tmp.path());
    let base = s.url();
    let cases: Vec<(&str, Value, &str)> = vec![
        ("motion", json!("not an object"), "malformed"),
        ("motion", json!({"hints": []}), "malformed"),
        (
            "motion",
            {
                let mut v = scene();
                v["mask"] = json!(png_b64(&image::DynamicImage::new_luma8(64, 48)));
                v
            },
            "64x48",
        ),
        (
            "motion",
            {
                let mut v = scene();
                v["mask"] = json!("%%%");
                v
            },
            "base64",
        ),
        (
            "motion",
            {
                let mut v = scene();
                v["hints"] = json!([{"x": 5000.0, "y": 10.0, "u": 1.0, "v": 0.0}]);
                v
            },
            "outside",
        ),
        (
            "motion",
            {
                let mut v = scene();
                v["hints"] = json!([]);
                v
            },
            "no hints",
        ),
        (
            // A runaway speed is refused at once instead of simulating forever.
            "motion",
            {
                let mut v = scene();
                v["hints"] = json!([{"x": 500.0, "y": 600.0, "u": 1e20, "v": 0.0}]);
                v["sim"] = json!("2d");
                v
            },
            "px per frame",
        ),
        (
            "motion",
            {
                let mut v = scene();
                let points: Vec<[f32; 2]> = (0..100_000)
                    .map(|k| {
                        let a = k as f32 * std::f32::consts::TAU / 100_000.0;
                        [500.0 + 100.0 * a.cos(), 400.0 + 100.0 * a.sin()]
                    })
                    .collect();
                v["obstacles"] = json!([{"kind": "polygon", "points": points}]);
                v
            },
            "at most",
        ),
        (
            "motion",
            {
                let mut v = scene();
                v["sim"] = json!("magic");
                v
            },
            "sim must be",
        ),
        (
            "motion",
            {
                let mut v = scene();
                v["obstacles"] = json!([{"kind": "disc", "x": -5.0, "y": 1.0, "r": 3.0}]);
                v
            },
            "outside",
        ),
        (
            "preview",
            {
                let mut v = scene();
                v["size"] = json!(100000);
                v
            },
            "size",
        ),
        (
            "export",
            {
                let mut v = scene();
                v["name"] = json!("../escape");
                v
            },
            "not allowed",
        ),
        (
            "export",
            {
                let mut v = scene();
                v["name"] = json!("/etc/passwd");
                v
            },
            "not allowed",
        ),
        (
            "export",
            {
                let mut v = scene();
                v["format"] = json!("exe");
                v
            },
            "format",
        ),
        (
            "preview",
            {
                let mut v = scene();
                v["renderer"] = json!("checkpoint");
                v
            },
            "no checkpoint",
        ),
    ];
    for (endpoint, body, needle) in cases {
        let (code, r) = post(&format!("{base}api/{endpoint}"), &body);
        assert_eq!(code, 400, "{endpoint} {body}: {r}");
        assert!(
            r["error"].as_str().unwrap().contains(needle),
            "{endpoint}: '{}' lacks '{needle}'",
            r["error"]
        );
    }
    // An oversized upload.
    let huge = format!(
        "{{\"mask\": \"{}\", \"hints\": []}}",
        "A".repeat(editor::BODY_LIMIT + 1024)
    );
    let mut r = agent()
        .post(&format!("{base}api/motion"))
        .header("Content-Type", "application/json")
        .send(huge.as_bytes())
        .unwrap();
    assert_eq!(r.status().as_u16(), 400);
    assert!(r.body_mut().read_to_string().unwrap().contains("too large"));
    // Unknown jobs and frames.
    assert_eq!(get(&format!("{base}api/jobs/999")).0, 404);
    assert_eq!(get(&format!("{base}api/jobs/abc")).0, 400);
    assert_eq!(get(&format!("{base}api/jobs/1/frames/0")).0, 404);
    // Still serving, and nothing was written.
    assert_eq!(get(&format!("{base}api/info")).0, 200);
    assert_eq!(std::fs::read_dir(tmp.path()).unwrap().count(), 0);
}

#[test]
fn the_loop_preview_can_use_a_checkpoint() {
    let Some(official) = testkit::shared_for_test("fixtures/official") else {
        return;
    };
    let tmp = tempfile::tempdir().unwrap();
    let s = editor::Server::start(&editor::EditorConfig {
        image: example("chenonceau.jpg"),
        out_dir: tmp.path().to_path_buf(),
        checkpoint: Some(official.join("slr_v1_random_init.pth")),
        addr: "127.0.0.1:0".parse().unwrap(),
        device: burn::prelude::Device::flex(),
        depth: None,
        translation: None,
    })
    .unwrap();
    let base = s.url();
    assert!(
        get(&format!("{base}api/info")).1["checkpoint"]
            .as_str()
            .unwrap()
            .ends_with("slr_v1_random_init.pth")
    );
    let mut req = scene();
    req["size"] = json!(64);
    req["frames"] = json!(2);
    req["renderer"] = json!("checkpoint");
    req["steps"] = json!(5);
    let (code, p) = post(&format!("{base}api/preview"), &req);
    assert_eq!(code, 200, "{p}");
    let j = wait(&base, p["job"].as_u64().unwrap());
    assert_eq!(j["state"], "done", "{j}");
    assert_eq!(
        (
            j["frames"].as_u64(),
            j["width"].as_u64(),
            j["height"].as_u64()
        ),
        (Some(2), Some(64), Some(48))
    );
}

#[test]
fn concurrent_exports_each_get_their_own_folder_and_links_are_not_followed() {
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("out");
    std::fs::create_dir_all(&out).unwrap();
    // A link planted where an export would write: it must neither be followed nor block.
    let victim = tmp.path().join("victim.txt");
    std::fs::write(&victim, b"keep").unwrap();
    #[cfg(unix)]
    std::os::unix::fs::symlink(&victim, out.join("clip")).unwrap();
    let s = server(&out);
    let base = s.url();
    let jobs: Vec<u64> = (0..3)
        .map(|_| {
            let mut req = scene();
            req["name"] = json!("clip");
            req["format"] = json!("gif");
            req["frames"] = json!(2);
            req["sim"] = json!("none");
            let (code, e) = post(&format!("{base}api/export"), &req);
            assert_eq!(code, 200, "{e}");
            e["job"].as_u64().unwrap()
        })
        .collect();
    let mut folders = Vec::new();
    for id in jobs {
        let j = wait(&base, id);
        assert_eq!(j["state"], "done", "{j}");
        let files = j["files"].as_array().unwrap();
        assert_eq!(files.len(), 5, "{j}");
        let folder = files[0]
            .as_str()
            .unwrap()
            .split('/')
            .next()
            .unwrap()
            .to_string();
        assert!(sim::read_flow(&out.join(&folder).join("motion.flo")).is_ok());
        folders.push(folder);
    }
    folders.sort();
    assert_eq!(folders, ["clip-2", "clip-3", "clip-4"]);
    assert_eq!(std::fs::read(&victim).unwrap(), b"keep");
}

#[test]
fn idle_half_open_connections_are_closed() {
    use std::io::Read;
    let tmp = tempfile::tempdir().unwrap();
    let s = server(tmp.path());
    let mut idle = std::net::TcpStream::connect(s.addr).unwrap();
    idle.set_read_timeout(Some(Duration::from_secs(editor::HEADER_TIMEOUT_SECS + 30)))
        .unwrap();
    let t = std::time::Instant::now();
    let mut buf = [0u8; 64];
    // The server closes the connection (a read of 0 bytes, or a reset) instead of waiting.
    let n = idle.read(&mut buf).unwrap_or(0);
    assert!(
        t.elapsed().as_secs() <= editor::HEADER_TIMEOUT_SECS + 10,
        "closed after {:?}",
        t.elapsed()
    );
    // hyper may answer 408 before closing; nothing else.
    assert!(n == 0 || String::from_utf8_lossy(&buf[..n]).contains("408"));
    let (code, _) = get(&format!("{}api/info", s.url()));
    assert_eq!(code, 200);
}

#[test]
fn objects_and_textures_are_checked_by_the_api() {
    let tmp = tempfile::tempdir().unwrap();
    let s = server(tmp.path());
    let base = s.url();
    let opaque = image::DynamicImage::ImageRgba8(image::RgbaImage::from_pixel(
        30,
        20,
        image::Rgba([255, 0, 0, 255]),
    ));
    let mut with_object = scene();
    with_object["sim"] = json!("2d");
    with_object["objects"] = json!([{"image": png_b64(&opaque), "x": 400.0, "y": 600.0}]);
    // A good object is taken (its solidity is tested through the CLI: tests/edit.rs).
    let (code, r) = post(&format!("{base}api/motion"), &with_object);
    assert_eq!(code, 200, "{r}");
    // Bad input: no alpha, outside the photo, a texture with the pixel renderer, a bad mix.
    let rgb = image::DynamicImage::ImageRgb8(image::RgbImage::new(8, 8));
    for (objects, needle) in [
        (
            json!([{"image": png_b64(&rgb), "x": 10.0, "y": 10.0}]),
            "alpha",
        ),
        (
            json!([{"image": png_b64(&opaque), "x": 5000.0, "y": 10.0}]),
            "outside",
        ),
        (
            json!([{"image": "not base64!", "x": 10.0, "y": 10.0}]),
            "base64",
        ),
    ] {
        let mut sc = scene();
        sc["objects"] = objects;
        let (code, r) = post(&format!("{base}api/motion"), &sc);
        assert_eq!(code, 400, "{r}");
        assert!(r["error"].as_str().unwrap().contains(needle), "{r}");
    }
    let mut textured = scene();
    textured["background_texture"] = json!({"data": png_b64(&rgb), "name": "sky.png", "mix": 0.75});
    textured["frames"] = json!(4);
    let (code, r) = post(&format!("{base}api/preview"), &textured);
    assert_eq!(code, 400, "{r}");
    assert!(
        r["error"].as_str().unwrap().contains("checkpoint renderer"),
        "{r}"
    );
    textured["background_texture"]["mix"] = json!(1.5);
    let (code, r) = post(&format!("{base}api/motion"), &textured);
    assert_eq!(code, 400, "{r}");
    assert!(r["error"].as_str().unwrap().contains("[0, 1]"), "{r}");
}

#[test]
fn a_depth_given_at_start_shapes_the_surface_simulation() {
    let out = tempfile::tempdir().unwrap();
    let plain = server(out.path());
    // Depth growing fast to the right (as `slr edit --depth-model` would give one).
    let tilted = editor::Server::start(&editor::EditorConfig {
        image: example("chenonceau.jpg"),
        out_dir: out.path().to_path_buf(),
        checkpoint: None,
        addr: "127.0.0.1:0".parse().unwrap(),
        device: burn::prelude::Device::flex(),
        depth: Some(sim::DepthMap::from_fn(512, 384, |x, _| {
            1.0 + x as f32 / 20.0
        })),
        translation: None,
    })
    .unwrap();
    let (a, ma) = post(&format!("{}api/motion", plain.url()), &scene());
    let (b, mb) = post(&format!("{}api/motion", tilted.url()), &scene());
    assert_eq!((a, b), (200, 200), "{ma} {mb}");
    assert_ne!(ma["viz"], mb["viz"], "the depth changed nothing");
}

#[test]
fn a_motion_translator_given_at_start_refines_the_exported_motion() {
    let Some(official) = testkit::shared_for_test("fixtures/official") else {
        return;
    };
    let device = burn::prelude::Device::flex();
    let ckpt = model::Checkpoint::open(&official.join("motion_random_init.pth")).unwrap();
    let net = model::MotionTranslator::load(&ckpt, &device).unwrap();
    let export = |translation: Option<infer::Translation>, out: &Path| {
        let s = editor::Server::start(&editor::EditorConfig {
            image: example("chenonceau.jpg"),
            out_dir: out.to_path_buf(),
            checkpoint: None,
            addr: "127.0.0.1:0".parse().unwrap(),
            device: device.clone(),
            depth: None,
            translation,
        })
        .unwrap();
        let base = s.url();
        let mut req = scene();
        req["name"] = json!("clip");
        req["format"] = json!("gif");
        req["frames"] = json!(2);
        req["sim"] = json!("none");
        let (code, e) = post(&format!("{base}api/export"), &req);
        assert_eq!(code, 200, "{e}");
        let j = wait(&base, e["job"].as_u64().unwrap());
        assert_eq!(j["state"], "done", "{j}");
        out.join("clip")
    };
    let (a, b) = (tempfile::tempdir().unwrap(), tempfile::tempdir().unwrap());
    let plain_dir = export(None, a.path());
    let refined_dir = export(
        Some(infer::Translation {
            net: net.clone(),
            size: 256,
            official_hint_scale: false,
        }),
        b.path(),
    );
    let plain = sim::read_flow(&plain_dir.join("motion.flo")).unwrap();
    let got = sim::read_flow(&refined_dir.join("motion.flo")).unwrap();
    assert_eq!((got.width(), got.height()), (256, 256));
    // As `slr animate --motion-checkpoint`: the translator on the plain motion, the fluid being
    // the painted mask less the obstacles.
    let fluid = sim::Mask::load(&plain_dir.join("mask.png"))
        .unwrap()
        .minus(&sim::Mask::load(&plain_dir.join("obstacles.png")).unwrap());
    let still = infer::Still::load(&example("chenonceau.jpg")).unwrap();
    let want = infer::refine_motion(&net, &still, &fluid, &plain, 256, false, &device).unwrap();
    let err = got
        .into_planar()
        .iter()
        .zip(want.into_planar())
        .map(|(a, b)| (a - b).abs())
        .fold(0.0f32, f32::max);
    assert!(err < 1e-5, "max |exported - refine_motion| = {err}");
}
