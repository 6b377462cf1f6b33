use burn::prelude::*;
use std::time::Instant;

fn time<F: FnMut()>(name: &str, mut f: F) {
    f();
    let mut v = vec![];
    for _ in 0..3 {
        let t = Instant::now();
        f();
        v.push(t.elapsed().as_secs_f64());
    }
    v.sort_by(|a, b| a.partial_cmp(b).unwrap());
    println!("{name}: {:.1} ms", v[1] * 1e3);
}

fn main() {
    let d = Device::flex();
    let s = Tensor::<4>::random([1, 6, 1370, 1370], burn::tensor::Distribution::Default, &d);
    time("softmax 6x1370x1370", || {
        let _ = burn::tensor::activation::softmax(s.clone(), 3).into_data();
    });
    let x = Tensor::<3>::random([1, 1370, 1536], burn::tensor::Distribution::Default, &d);
    time("gelu 1370x1536", || {
        let _ = burn::tensor::activation::gelu(x.clone()).into_data();
    });
    time("gelu native 1370x1536", || {
        let _ = model::cpu::gelu(x.clone()).into_data();
    });
    let q = Tensor::<4>::random([1, 6, 1370, 64], burn::tensor::Distribution::Default, &d);
    time("q k^T", || {
        let _ = q.clone().matmul(q.clone().swap_dims(2, 3)).into_data();
    });
    let kt = Tensor::<4>::random([1, 6, 64, 1370], burn::tensor::Distribution::Default, &d);
    time("q kT(contiguous)", || {
        let _ = q.clone().matmul(kt.clone()).into_data();
    });
    time("q (k^T materialised by reshape)", || {
        let k2 = q
            .clone()
            .swap_dims(2, 3)
            .reshape([6 * 64, 1370])
            .reshape([1, 6, 64, 1370]);
        let _ = q.clone().matmul(k2).into_data();
    });
    let tok = Tensor::<3>::random([1, 1370, 384], burn::tensor::Distribution::Default, &d);
    time("q from tokens view . k view^T", || {
        let qv = tok.clone().reshape([1, 1370, 6, 64]).swap_dims(1, 2);
        let kv = tok.clone().reshape([1, 1370, 6, 64]).permute([0, 2, 3, 1]);
        let _ = qv.matmul(kv).into_data();
    });
    time("p v", || {
        let _ = s.clone().matmul(q.clone()).into_data();
    });
    let a = Tensor::<2>::random([1370, 384], burn::tensor::Distribution::Default, &d);
    let w = Tensor::<2>::random([384, 1536], burn::tensor::Distribution::Default, &d);
    time("linear 1370x384x1536", || {
        let _ = a.clone().matmul(w.clone()).into_data();
    });
    let y = Tensor::<3>::random([1, 1370, 384], burn::tensor::Distribution::Default, &d);
    time("layernorm-like 1370x384", || {
        let mean = y.clone().mean_dim(2);
        let c = y.clone() - mean;
        let var = c.clone().powi_scalar(2).mean_dim(2);
        let _ = (c / (var + 1e-6).sqrt()).into_data();
    });
    // One ViT-S layer's pieces at 518x518 (1370 tokens).
    let wq = Tensor::<2>::random([384, 384], burn::tensor::Distribution::Default, &d);
    let wqkv = Tensor::<2>::random([384, 1152], burn::tensor::Distribution::Default, &d);
    let w2 = Tensor::<2>::random([1536, 384], burn::tensor::Distribution::Default, &d);
    let h = Tensor::<2>::random([1370, 1536], burn::tensor::Distribution::Default, &d);
    time("linear 1370x384x384 (q)", || {
        let _ = a.clone().matmul(wq.clone()).into_data();
    });
    time("linear 1370x384x1152 (qkv fused)", || {
        let _ = a.clone().matmul(wqkv.clone()).into_data();
    });
    time("linear 1370x1536x384 (fc2)", || {
        let _ = h.clone().matmul(w2.clone()).into_data();
    });
    let bias = Tensor::<1>::random([1536], burn::tensor::Distribution::Default, &d);
    time("bias add 1370x1536", || {
        let _ = (h.clone() + bias.clone().reshape([1, 1536])).into_data();
    });
    time("split heads copy (reshape+swap) 1370x384", || {
        let t = y.clone().reshape([1, 1370, 6, 64]).swap_dims(1, 2);
        let _ = model::cpu::attention(t.clone(), t.clone(), t, 0.125).into_data();
    });
    time("attention native 6x1370x64", || {
        let _ = model::cpu::attention(q.clone(), q.clone(), q.clone(), 0.125).into_data();
    });
    time("layernorm burn 1370x384 (real)", || {
        let mean = y.clone().mean_dim(2);
        let c = y.clone() - mean;
        let var = c.clone().powi_scalar(2).mean_dim(2);
        let r = c / (var + 1e-6).sqrt();
        let _ = (r * bias.clone().narrow(0, 0, 384).reshape([1, 1, 384])
            + bias.clone().narrow(0, 0, 384).reshape([1, 1, 384]))
        .into_data();
    });
    let cfg = model::depth::DepthAnythingConfig::small_v2();
    let net =
        model::depth::DepthAnything::load(&model::Checkpoint::fresh(3, None), &cfg, &d).unwrap();
    let img = Tensor::<4>::random([1, 3, 518, 518], burn::tensor::Distribution::Default, &d);
    time("backbone", || {
        let _: Vec<_> = net
            .backbone
            .forward(img.clone())
            .into_iter()
            .map(|t| t.into_data())
            .collect();
    });
    let states = net.backbone.forward(img.clone());
    time("neck", || {
        let _: Vec<_> = net
            .neck
            .forward(states.clone(), [37, 37])
            .into_iter()
            .map(|t| t.into_data())
            .collect();
    });
    let fused = net.neck.forward(states.clone(), [37, 37]);
    for f in &fused {
        println!("fused {:?}", f.dims());
    }
    time("head", || {
        let _ = net.head.forward(fused.clone(), [518, 518]).into_data();
    });
    let x296 = Tensor::<4>::random([1, 64, 296, 296], burn::tensor::Distribution::Default, &d);
    let x518 = Tensor::<4>::random([1, 32, 518, 518], burn::tensor::Distribution::Default, &d);
    let w64 = Tensor::<4>::random([32, 64, 3, 3], burn::tensor::Distribution::Default, &d);
    let w32 = Tensor::<4>::random([32, 32, 3, 3], burn::tensor::Distribution::Default, &d);
    let opts = burn::tensor::ops::ConvOptions::new([1, 1], [1, 1], [1, 1], 1);
    time("conv 3x3 64->32 at 296", || {
        let _ = model::cpu::conv2d(x296.clone(), w64.clone(), None, opts.clone()).into_data();
    });
    time("conv 3x3 32->32 at 518", || {
        let _ = model::cpu::conv2d(x518.clone(), w32.clone(), None, opts.clone()).into_data();
    });
    time("bilinear 32x296 -> 518", || {
        let _ = model::layers::interpolate(
            x296.clone().narrow(1, 0, 32),
            [518, 518],
            model::layers::Interpolation::Bilinear {
                align_corners: true,
            },
        )
        .into_data();
    });
    let t37 = Tensor::<4>::random([1, 48, 37, 37], burn::tensor::Distribution::Default, &d);
    let wt = Tensor::<4>::random([48, 48, 4, 4], burn::tensor::Distribution::Default, &d);
    let bt = Tensor::<1>::random([48], burn::tensor::Distribution::Default, &d);
    time("conv_transpose 4x4 stride 4, 48 ch, 37 -> 148", || {
        let _ = burn::tensor::module::conv_transpose2d(
            t37.clone(),
            wt.clone(),
            Some(bt.clone()),
            burn::tensor::ops::ConvTransposeOptions::new([4, 4], [0, 0], [0, 0], [1, 1], 1),
        )
        .into_data();
    });
    let f148 = Tensor::<4>::random([1, 64, 148, 148], burn::tensor::Distribution::Default, &d);
    let w6464 = Tensor::<4>::random([64, 64, 3, 3], burn::tensor::Distribution::Default, &d);
    time("conv 3x3 64->64 at 148", || {
        let _ = model::cpu::conv2d(f148.clone(), w6464.clone(), None, opts.clone()).into_data();
    });
    time("bilinear x2 64x148 -> 296 (align_corners)", || {
        let _ = model::layers::interpolate(
            f148.clone(),
            [296, 296],
            model::layers::Interpolation::Bilinear {
                align_corners: true,
            },
        )
        .into_data();
    });
    time("whole", || {
        let _ = net.forward(img.clone()).into_data();
    });
}
