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
    time("whole", || {
        let _ = net.forward(img.clone()).into_data();
    });
}
