//! The training loader: batches independent of the number of workers, balanced sampling.

use std::sync::Arc;

use data::{Dataset, DatasetKind, SampleOptions, Split};
use train::{Loader, LoaderOptions};

#[test]
fn batches_are_the_same_whatever_the_number_of_workers() {
    let Some(root) = testkit::shared_for_test("data/datasets/holynski_sample") else {
        return;
    };
    let ds = Arc::new(Dataset::open(DatasetKind::Holynski, &root, Split::Train).unwrap());
    let device = burn::prelude::Device::flex();
    let opts = |workers| LoaderOptions {
        batch: 2,
        workers,
        prefetch: 2,
        seed: 5,
        epoch: 1,
        batches: Some(3),
        first_batch: 0,
        balanced: false,
        sample: SampleOptions {
            size: 64,
            augment: true,
            hints: false,
        },
        cache_bytes: 1 << 30,
    };
    let one: Vec<_> = Loader::new(ds.clone(), opts(1), &device)
        .map(|b| b.unwrap())
        .collect();
    let two: Vec<_> = Loader::new(ds.clone(), opts(2), &device)
        .map(|b| b.unwrap())
        .collect();
    assert_eq!(one.len(), 3);
    for (a, b) in one.iter().zip(&two) {
        assert_eq!(a.index, b.index);
        assert_eq!(a.clips, b.clips);
        assert_eq!(a.frames[1].dims(), [2, 3, 64, 64]);
        assert_eq!(a.flow.dims(), [2, 2, 64, 64]);
        assert_eq!(a.alpha_label.dims(), [2, 1, 64, 64]);
        let d: f32 = (a.frames[0].clone() - b.frames[0].clone())
            .abs()
            .max()
            .into_scalar();
        assert_eq!(d, 0.0);
    }
    // Another epoch gives other items.
    let other: Vec<_> = Loader::new(
        ds,
        LoaderOptions {
            epoch: 2,
            ..opts(2)
        },
        &device,
    )
    .map(|b| b.unwrap())
    .collect();
    assert_ne!(
        one.iter().map(|b| b.index.clone()).collect::<Vec<_>>(),
        other.iter().map(|b| b.index.clone()).collect::<Vec<_>>()
    );
}

#[test]
fn balanced_sampling_draws_nine_in_ten_from_the_shallow_list() {
    let Some(root) = testkit::shared_for_test("data/datasets/holynski_sample") else {
        return;
    };
    let ds = Dataset::open(DatasetKind::Holynski, &root, Split::Train).unwrap();
    let opts = LoaderOptions {
        batch: 1,
        workers: 1,
        prefetch: 1,
        seed: 0,
        epoch: 0,
        batches: None,
        first_batch: 0,
        balanced: true,
        sample: SampleOptions {
            size: 32,
            augment: false,
            hints: false,
        },
        cache_bytes: 1 << 30,
    };
    let mut cache = train::ClipCache::default();
    let shallow = (0..40)
        .filter(|&i| train::make_item(&ds, &mut cache, &opts, i).unwrap().shallow)
        .count();
    // 0.9 + 0.1 x (2 shallow of 4 clips) = 0.95 expected.
    assert!(shallow >= 32, "{shallow} of 40");
}
