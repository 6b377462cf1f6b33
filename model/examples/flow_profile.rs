//! Times RAFT's parts at `slr bench`'s size (256x448, random weights): the encoders, the
//! correlation pyramid, one lookup, one update, its convolutions and activations.

use burn::prelude::*;
use model::flow::{CORR_LEVELS, CORR_RADIUS, CorrPyramid, Raft};
use std::time::Instant;

fn time<F: FnMut()>(name: &str, mut f: F) {
    f();
    let mut v: Vec<f64> = (0..5)
        .map(|_| {
            let t = Instant::now();
            f();
            t.elapsed().as_secs_f64()
        })
        .collect();
    v.sort_by(|a, b| a.total_cmp(b));
    println!("{name}: {:.1} ms", v[2] * 1e3);
}

fn main() {
    let d = Device::flex();
    let raft = Raft::load(&model::Checkpoint::fresh(4, None), &d).unwrap();
    let rand =
        |dims: [usize; 4]| Tensor::<4>::random(dims, burn::tensor::Distribution::Default, &d);
    let (a, b) = (rand([1, 3, 256, 448]), rand([1, 3, 256, 448]));
    time("whole, 12 updates", || {
        let _ = raft.flow(a.clone(), b.clone(), 12).into_data();
    });
    time("encoders", || {
        let (f1, f2, c) = raft.encode(a.clone(), b.clone());
        let _ = (f1.into_data(), f2.into_data(), c.into_data());
    });
    let (f1, f2, ctx) = raft.encode(a.clone(), b.clone());
    time("correlation pyramid", || {
        let p = CorrPyramid::new(f1.clone(), f2.clone(), CORR_LEVELS, CORR_RADIUS);
        std::hint::black_box(p);
    });
    let pyramid = CorrPyramid::new(f1.clone(), f2.clone(), CORR_LEVELS, CORR_RADIUS);
    let coords = rand([1, 2, 32, 56]) * 40.0;
    time("lookup", || {
        let _ = pyramid.lookup(coords.clone()).into_data();
    });
    let corr = pyramid.lookup(coords.clone());
    let hidden = ctx.clone().narrow(1, 0, 128);
    let context = raft.update.context(ctx.narrow(1, 128, 128));
    let flow = rand([1, 2, 32, 56]);
    time("update", || {
        let (h, f) = raft
            .update
            .forward(hidden.clone(), &context, corr.clone(), flow.clone());
        let _ = (h.into_data(), f.into_data());
    });
    time("mask + upsample", || {
        let m = raft.update.mask(hidden.clone());
        let _ = model::flow::upsample_convex(flow.clone(), m).into_data();
    });
    let x384 = rand([1, 384, 32, 56]);
    let w15 = rand([128, 384, 1, 5]);
    let opts = burn::tensor::ops::ConvOptions::new([1, 1], [0, 2], [1, 1], 1);
    time("conv 1x5 384->128 (one of six GRU convs)", || {
        let _ = model::cpu::conv2d(x384.clone(), w15.clone(), None, opts.clone()).into_data();
    });
    let x256 = rand([1, 256, 32, 56]);
    let w3 = rand([192, 256, 3, 3]);
    let opts3 = burn::tensor::ops::ConvOptions::new([1, 1], [1, 1], [1, 1], 1);
    time("conv 3x3 256->192 (convcorr2)", || {
        let _ = model::cpu::conv2d(x256.clone(), w3.clone(), None, opts3.clone()).into_data();
    });
    let h128 = rand([1, 128, 32, 56]);
    time("sigmoid 128x32x56", || {
        let _ = model::cpu::sigmoid(h128.clone()).into_data();
    });
    time("tanh 128x32x56", || {
        let _ = model::cpu::tanh(h128.clone()).into_data();
    });
    time("cat [128, 256] x 32x56", || {
        let _ = Tensor::cat(vec![h128.clone(), x256.clone()], 1).into_data();
    });
}
