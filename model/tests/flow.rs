//! RAFT against torchvision's `raft_large` on the fixture (random weights,
//! `../shared/fixtures/flow`): the encoders and the flow after each update.

use burn::prelude::*;
use model::flow::Raft;
use model::{tensor_from_vec, tensor_to_vec};

mod common;
use common::{npy, rel};

#[test]
fn the_forward_matches_torchvision() {
    let Some(dir) = testkit::shared_for_test("fixtures/flow") else {
        return;
    };
    let device = Device::flex();
    let raft = Raft::open(&dir.join("raft_large_random_init.pth"), &device).unwrap();
    let load = |name: &str| {
        let a = npy(&dir, name);
        let [b, c, h, w] = a.shape[..] else { panic!() };
        tensor_from_vec(a.data, [b, c, h, w], &device)
    };
    let (image1, image2) = (load("image1.npy"), load("image2.npy"));
    let (fmap1, _, context) = raft.encode(image1.clone(), image2.clone());
    for (t, name) in [(fmap1, "feature_map1.npy"), (context, "context.npy")] {
        let r = npy(&dir, name);
        assert_eq!(t.dims().to_vec(), r.shape);
        let e = rel(&tensor_to_vec(t), &r.data);
        assert!(e <= 1e-4, "{name}: {e}");
    }
    let flows = raft.forward(image1.clone(), image2.clone(), 4);
    // Only the last upsampled: the same values.
    let last = tensor_to_vec(raft.flow(image1, image2, 4));
    assert_eq!(last, tensor_to_vec(flows[3].clone()));
    for (i, f) in flows.into_iter().enumerate() {
        let r = npy(&dir, &format!("flow_update{}.npy", i + 1));
        assert_eq!(f.dims().to_vec(), r.shape);
        let e = rel(&tensor_to_vec(f), &r.data);
        eprintln!("flow after update {}: {e}", i + 1);
        assert!(e <= 1e-3, "flow after update {}: {e}", i + 1);
    }
}

#[test]
fn frames_too_large_or_too_small_are_refused_before_any_work() {
    let Some(dir) = testkit::shared_for_test("fixtures/flow") else {
        return;
    };
    let device = Device::flex();
    let raft = Raft::open(&dir.join("raft_large_random_init.pth"), &device).unwrap();
    // 4K frames: a 67 GB correlation volume.
    let (h, w) = (2160, 3840);
    let frame = vec![0u8; h * w * 3];
    let err = raft
        .predict(&frame, &frame, [h, w], 1, &device)
        .unwrap_err()
        .to_string();
    assert!(err.contains("GB"), "{err}");
    let small = vec![0u8; 40 * 40 * 3];
    let err = raft
        .predict(&small, &small, [40, 40], 1, &device)
        .unwrap_err()
        .to_string();
    assert!(err.contains("64 pixels"), "{err}");
}
