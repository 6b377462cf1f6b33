//! The editor in real headless Chromium (Debian's `chromium` + `chromedriver`, driven over
//! WebDriver): paint a mask stroke over the river, drag one arrow, ask for the loop preview, and
//! check that the frames move inside the painted band and stay static outside it. A screenshot
//! goes to `$CARGO_TARGET_TMPDIR/editor_e2e.png`.

use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use base64::Engine;
use serde_json::{Value, json};

fn agent() -> ureq::Agent {
    ureq::Agent::config_builder()
        .http_status_as_error(false)
        .timeout_global(Some(Duration::from_secs(120)))
        .build()
        .into()
}

/// A minimal W3C WebDriver client.
struct Driver {
    base: String,
    session: String,
    child: Child,
}

impl Driver {
    fn start(profile: &Path) -> Option<Self> {
        let (chromium, chromedriver) = (
            Path::new("/usr/bin/chromium"),
            Path::new("/usr/bin/chromedriver"),
        );
        if !chromium.exists() || !chromedriver.exists() {
            assert!(
                std::env::var_os("SLR_ALLOW_SKIP").is_some_and(|v| !v.is_empty() && v != "0"),
                "Debian's chromium and chromium-driver are needed (.ci/run installs them); \
                 set SLR_ALLOW_SKIP=1 to skip this test"
            );
            eprintln!(
                "skipping (SLR_ALLOW_SKIP): Debian's chromium and chromium-driver are not installed"
            );
            return None;
        }
        let port = std::net::TcpListener::bind("127.0.0.1:0")
            .unwrap()
            .local_addr()
            .unwrap()
            .port();
        let child = Command::new(chromedriver)
            .arg(format!("--port={port}"))
            .stdout(Stdio::null())
            .stderr(Stdio::null())
            .spawn()
            .unwrap();
        let base = format!("http://127.0.0.1:{port}");
        let t0 = Instant::now();
        while agent().get(&format!("{base}/status")).call().is_err() {
            assert!(
                t0.elapsed() < Duration::from_secs(20),
                "chromedriver did not start"
            );
            std::thread::sleep(Duration::from_millis(100));
        }
        let caps = json!({"capabilities": {"alwaysMatch": {"browserName": "chrome", "goog:chromeOptions": {
            "binary": chromium,
            "args": ["--headless=new", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
                     "--disable-background-networking", "--disable-component-update", "--disable-sync",
                     "--disable-dev-shm-usage", format!("--user-data-dir={}", profile.display()), "--window-size=1500,1000"]
        }}}});
        let mut d = Self {
            base,
            session: String::new(),
            child,
        };
        let r = d.call("POST", "/session", Some(caps));
        d.session = r["sessionId"]
            .as_str()
            .unwrap_or_else(|| panic!("no session: {r}"))
            .to_string();
        Some(d)
    }

    fn call(&self, method: &str, path: &str, body: Option<Value>) -> Value {
        let url = if self.session.is_empty() {
            format!("{}{path}", self.base)
        } else {
            format!("{}/session/{}{path}", self.base, self.session)
        };
        let mut r = match (method, body) {
            ("POST", b) => agent()
                .post(&url)
                .send_json(b.unwrap_or(json!({})))
                .unwrap(),
            ("DELETE", _) => agent().delete(&url).call().unwrap(),
            _ => agent().get(&url).call().unwrap(),
        };
        let v: Value = r.body_mut().read_json().unwrap();
        v["value"].clone()
    }

    fn js(&self, script: &str) -> Value {
        self.call(
            "POST",
            "/execute/sync",
            Some(json!({"script": script, "args": []})),
        )
    }

    fn element(&self, css: &str) -> String {
        let v = self.call(
            "POST",
            "/element",
            Some(json!({"using": "css selector", "value": css})),
        );
        v.as_object()
            .and_then(|o| o.values().next())
            .and_then(|e| e.as_str())
            .unwrap_or_else(|| panic!("no element {css}: {v}"))
            .to_string()
    }

    fn click(&self, css: &str) {
        let e = self.element(css);
        self.call("POST", &format!("/element/{e}/click"), None);
    }

    /// A pointer drag through `points` (viewport CSS pixels).
    fn drag(&self, points: &[(f64, f64)]) {
        let mut actions = vec![
            json!({"type": "pointerMove", "duration": 0, "x": points[0].0 as i64, "y": points[0].1 as i64}),
            json!({"type": "pointerDown", "button": 0}),
        ];
        for p in &points[1..] {
            actions.push(
                json!({"type": "pointerMove", "duration": 30, "x": p.0 as i64, "y": p.1 as i64}),
            );
        }
        actions.push(json!({"type": "pointerUp", "button": 0}));
        self.call("POST", "/actions", Some(json!({"actions": [{"type": "pointer", "id": "mouse", "parameters": {"pointerType": "mouse"}, "actions": actions}]})));
        self.call("DELETE", "/actions", None);
    }
}

impl Drop for Driver {
    fn drop(&mut self) {
        if !self.session.is_empty() {
            let _ = agent()
                .delete(&format!("{}/session/{}", self.base, self.session))
                .call();
        }
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

fn example(name: &str) -> PathBuf {
    data::repo_root().join("examples").join(name)
}

/// Starts the editor on the bundled example (with `checkpoint`, if any) and opens it in `d`;
/// returns the server and the map from photo pixels to viewport CSS pixels.
fn open_editor(
    d: &Driver,
    dir: &Path,
    checkpoint: Option<PathBuf>,
) -> (editor::Server, impl Fn(f64, f64) -> (f64, f64)) {
    let server = editor::Server::start(&editor::EditorConfig {
        image: example("chenonceau.jpg"),
        out_dir: dir.join("out"),
        checkpoint,
        addr: "127.0.0.1:0".parse().unwrap(),
        device: burn::prelude::Device::flex(),
        depth: None,
        translation: None,
    })
    .unwrap();
    d.call("POST", "/url", Some(json!({"url": server.url()})));
    let t0 = Instant::now();
    while d.js("return !!(window.slr && window.slr.ready)") != json!(true) {
        assert!(
            t0.elapsed() < Duration::from_secs(30),
            "the page did not load"
        );
        std::thread::sleep(Duration::from_millis(100));
    }
    let rect = d.js("const r = document.getElementById('view').getBoundingClientRect(); return [r.left, r.top, r.width / 1024];");
    let (left, top, k) = (
        rect[0].as_f64().unwrap(),
        rect[1].as_f64().unwrap(),
        rect[2].as_f64().unwrap(),
    );
    (server, move |x: f64, y: f64| (left + x * k, top + y * k))
}

/// Waits until the loop preview shows all `frames` frames (at most `limit`), failing on an
/// error the page shows.
fn wait_loop(d: &Driver, frames: usize, limit: Duration) {
    let t0 = Instant::now();
    while d.js("return window.slr.loopFrames") != json!(frames) {
        let err = d.js("const s = document.getElementById('status'); return s.className === 'error' ? s.textContent : null;");
        assert!(err.is_null(), "the page reports: {err}");
        assert!(t0.elapsed() < limit, "the preview did not finish");
        std::thread::sleep(Duration::from_millis(200));
    }
}

#[test]
fn paint_drag_preview_in_headless_chromium() {
    let tmp = tempfile::tempdir().unwrap();
    let Some(d) = Driver::start(&tmp.path().join("profile")) else {
        return;
    };
    // `at`: photo pixels -> viewport CSS pixels.
    let (server, at) = open_editor(&d, tmp.path(), None);
    // A band of water across the river: y in [580, 660] of the photo, x in [200, 800].
    d.js("const b = document.getElementById('brush'); b.value = 40; b.dispatchEvent(new Event('input'));");
    d.drag(&[
        at(200.0, 620.0),
        at(400.0, 620.0),
        at(600.0, 620.0),
        at(800.0, 620.0),
    ]);
    let painted = d.js("const c = window.slr.mask; const d = c.getContext('2d').getImageData(0, 0, c.width, c.height).data; let n = 0; for (let i = 3; i < d.length; i += 4) if (d[i] > 128) n++; return n;");
    assert!(
        painted.as_u64().unwrap() > 20_000,
        "the stroke painted {painted} pixels"
    );
    // One arrow, to the lower left, 2 px/frame (50 photo px at 25 px per px/frame).
    d.click("input[value=arrow]");
    d.drag(&[at(500.0, 620.0), at(480.0, 625.0), at(455.0, 642.0)]);
    assert_eq!(d.js("return window.slr.hints.length"), json!(1));
    d.click("#btnloop");
    wait_loop(&d, 30, Duration::from_secs(120));
    let first_ms = d.js("return window.slr.firstFrameMs").as_f64().unwrap();
    eprintln!("Preview loop -> first frame shown: {first_ms:.0} ms");
    let shot = d.call("GET", "/screenshot", None);
    let png = base64::engine::general_purpose::STANDARD
        .decode(shot.as_str().unwrap())
        .unwrap();
    let path = Path::new(env!("CARGO_TARGET_TMPDIR")).join("editor_e2e.png");
    std::fs::write(&path, &png).unwrap();
    eprintln!("screenshot: {}", path.display());
    // The frames move inside the painted band and not outside it (the preview is 256x192).
    let job = d.js("return window.slr.lastJob");
    let frame = |k: usize| {
        let bytes = agent()
            .get(&format!("{}api/jobs/{job}/frames/{k}", server.url()))
            .call()
            .unwrap()
            .body_mut()
            .read_to_vec()
            .unwrap();
        image::load_from_memory(&bytes).unwrap().to_rgb8()
    };
    let (a, b) = (frame(0), frame(12));
    assert_eq!(a.dimensions(), (256, 192));
    let s = 256.0 / 1024.0;
    let (mut inside, mut n_in, mut outside, mut n_out) = (0.0, 0, 0.0, 0);
    for y in 0..192u32 {
        for x in 0..256u32 {
            let (px, py) = ((x as f64 + 0.5) / s, (y as f64 + 0.5) / s);
            let d: f64 = (0..3)
                .map(|c| (a.get_pixel(x, y)[c] as f64 - b.get_pixel(x, y)[c] as f64).abs())
                .sum();
            let in_band = (240.0..=760.0).contains(&px) && (600.0..=640.0).contains(&py);
            let far = !(560.0..=700.0).contains(&py) || !(140.0..=860.0).contains(&px);
            if in_band {
                inside += d;
                n_in += 1;
            } else if far {
                outside += d;
                n_out += 1;
            }
        }
    }
    let (inside, outside) = (inside / n_in as f64, outside / n_out as f64);
    assert!(
        inside > 3.0,
        "the painted water must move: mean change {inside}"
    );
    assert_eq!(
        outside, 0.0,
        "everything outside the painted water is static"
    );
}

#[test]
fn insert_an_object_and_replace_the_background_in_headless_chromium() {
    let Some(official) = testkit::shared_for_test("fixtures/official") else {
        return;
    };
    let tmp = tempfile::tempdir().unwrap();
    let Some(d) = Driver::start(&tmp.path().join("profile")) else {
        return;
    };
    let (server, at) = open_editor(
        &d,
        tmp.path(),
        Some(official.join("slr_v1_random_init.pth")),
    );
    d.js("const b = document.getElementById('brush'); b.value = 40; b.dispatchEvent(new Event('input'));");
    d.drag(&[at(150.0, 620.0), at(500.0, 620.0), at(850.0, 620.0)]);
    d.click("input[value=arrow]");
    d.drag(&[at(700.0, 620.0), at(680.0, 625.0), at(655.0, 642.0)]);

    // An object uploaded through its file input (40x30 opaque green, a 2 px transparent border),
    // then dragged into the river with the Move tool.
    let obj = tmp.path().join("boat.png");
    image::RgbaImage::from_fn(44, 34, |x, y| {
        if (2..42).contains(&x) && (2..32).contains(&y) {
            image::Rgba([10, 200, 60, 255])
        } else {
            image::Rgba([0, 0, 0, 0])
        }
    })
    .save(&obj)
    .unwrap();
    let input = d.element("#objfile");
    d.call(
        "POST",
        &format!("/element/{input}/value"),
        Some(json!({"text": obj.to_str().unwrap()})),
    );
    let t0 = Instant::now();
    while d.js("return window.slr.objects.length") != json!(1) {
        assert!(
            t0.elapsed() < Duration::from_secs(10),
            "the object was not added"
        );
        std::thread::sleep(Duration::from_millis(100));
    }
    d.click("input[value=move]");
    d.drag(&[at(512.0, 384.0), at(420.0, 500.0), at(320.0, 620.0)]);
    let placed = d.js("const o = window.slr.objects[0]; return [o.x, o.y];");
    let (ox, oy) = (placed[0].as_f64().unwrap(), placed[1].as_f64().unwrap());
    assert!(
        (ox - 298.0).abs() < 4.0 && (oy - 603.0).abs() < 4.0,
        "the object is at {placed}"
    );

    // The background texture, all of it (mix 1), and the checkpoint renderer.
    let tex = tmp.path().join("sky.png");
    image::RgbImage::from_pixel(64, 64, image::Rgb([250, 0, 250]))
        .save(&tex)
        .unwrap();
    let input = d.element("#bgtex");
    d.call(
        "POST",
        &format!("/element/{input}/value"),
        Some(json!({"text": tex.to_str().unwrap()})),
    );
    let t0 = Instant::now();
    while d.js("return !!window.slr.textures.background") != json!(true) {
        assert!(
            t0.elapsed() < Duration::from_secs(10),
            "the texture was not read"
        );
        std::thread::sleep(Duration::from_millis(100));
    }
    d.js("const m = document.getElementById('bgmix'); m.value = 1; m.dispatchEvent(new Event('input')); document.getElementById('renderer').value = 'checkpoint';");
    let frame = |job: &Value, k: usize| {
        let bytes = agent()
            .get(&format!("{}api/jobs/{job}/frames/{k}", server.url()))
            .call()
            .unwrap()
            .body_mut()
            .read_to_vec()
            .unwrap();
        image::load_from_memory(&bytes).unwrap().to_rgb8()
    };
    d.click("#btnloop");
    wait_loop(&d, 30, Duration::from_secs(240));
    let replaced = frame(&d.js("return window.slr.lastJob"), 12);
    // The object in every frame where it is opaque: the preview is 256x192 (a quarter).
    let (px, py) = (((ox + 22.0) / 4.0) as u32, ((oy + 17.0) / 4.0) as u32);
    let job = d.js("return window.slr.lastJob");
    for k in [0, 12, 29] {
        assert_eq!(
            frame(&job, k).get_pixel(px, py).0,
            [10, 200, 60],
            "frame {k}"
        );
    }
    // Without the texture the same preview differs (the background layer was replaced).
    d.click("#cleartex");
    d.click("#btnloop");
    wait_loop(&d, 30, Duration::from_secs(240));
    let plain = frame(&d.js("return window.slr.lastJob"), 12);
    let changed: f64 = replaced
        .pixels()
        .zip(plain.pixels())
        .map(|(a, b)| {
            (0..3)
                .map(|c| (a[c] as f64 - b[c] as f64).abs())
                .sum::<f64>()
        })
        .sum::<f64>()
        / (256.0 * 192.0);
    assert!(
        changed > 5.0,
        "the replacement changed the frames by {changed} on average"
    );
    assert_eq!(plain.get_pixel(px, py).0, [10, 200, 60], "the object stays");
}
