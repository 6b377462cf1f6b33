//! Euler integration against the official code's displacements.
//!
//! `../shared/fixtures/official/parity/{w64,w256}_t{t}_disp_{fwd,bwd}.npy` were written by the
//! official `euler_integration` for the motion `{w64,w256}_motion.npy` with N = 60:
//! forward `Euler(M, t)`, backward `Euler(-M, N - t)`. They must be equal, bit for bit.

use std::path::Path;

use sim::{EulerIntegrator, MotionField, euler_displacement, read_flow_npy};

const N: usize = 60;
const TIMES: [usize; 4] = [0, 1, 17, 59];

fn load(dir: &Path, name: &str) -> MotionField {
    read_flow_npy(&dir.join(name)).unwrap_or_else(|e| panic!("{e}"))
}

fn negated(m: &MotionField) -> MotionField {
    let mut n = m.clone();
    n.scale(-1.0, -1.0);
    n
}

fn check(prefix: &str) {
    let Some(dir) = testkit::shared_for_test("fixtures/official/parity") else {
        return;
    };
    let motion = load(&dir, &format!("{prefix}_motion.npy"));
    let back = negated(&motion);
    let mut invalid_seen = 0;
    for t in TIMES {
        let fwd = euler_displacement(&motion, t);
        let bwd = euler_displacement(&back, N - t);
        let want_fwd = load(&dir, &format!("{prefix}_t{t}_disp_fwd.npy"));
        let want_bwd = load(&dir, &format!("{prefix}_t{t}_disp_bwd.npy"));
        assert_eq!(fwd, want_fwd, "{prefix} t={t} forward");
        assert_eq!(bwd, want_bwd, "{prefix} t={t} backward");
        let out = motion.width().max(motion.height()) as f32 + 1.0;
        invalid_seen += fwd.u().iter().chain(bwd.u()).filter(|&&u| u == out).count();
    }
    // The fixture is built so that pixels leave the frame: the rule is exercised.
    assert!(
        invalid_seen > 0,
        "{prefix}: no invalid pixel in the fixture"
    );
}

#[test]
fn euler_matches_the_official_displacements_w64() {
    check("w64");
}

#[test]
fn euler_matches_the_official_displacements_w256() {
    check("w256");
}

#[test]
fn one_incremental_pass_gives_every_frame_of_the_video() {
    let Some(dir) = testkit::shared_for_test("fixtures/official/parity") else {
        return;
    };
    let motion = load(&dir, "w64_motion.npy");
    let back = negated(&motion);
    // Forward frames in increasing t, backward frames need Euler(-M, N - t) for t = 0..N-1,
    // i.e. k = N..1: integrate once to N and keep what the fixture times need.
    let mut fwd = EulerIntegrator::new(&motion);
    let mut bwd = EulerIntegrator::new(&back);
    let mut bwd_at = std::collections::HashMap::new();
    for k in 0..=N {
        if k > 0 {
            bwd.step();
        }
        if TIMES.iter().any(|&t| N - t == k) {
            bwd_at.insert(k, bwd.displacement());
        }
    }
    for t in 0..N {
        if TIMES.contains(&t) {
            assert_eq!(
                fwd.displacement(),
                load(&dir, &format!("w64_t{t}_disp_fwd.npy")),
                "t={t}"
            );
            assert_eq!(
                bwd_at[&(N - t)],
                load(&dir, &format!("w64_t{t}_disp_bwd.npy")),
                "t={t}"
            );
        }
        fwd.step();
    }
}
