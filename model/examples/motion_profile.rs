//! Times the motion translator's forward on the CPU backend (flex) and its parts at their
//! shapes: `cargo run --release -p model --example motion_profile -- [W] [REPEATS]`
//! (random weights).

use std::time::Instant;

use burn::prelude::*;
use model::{Checkpoint, MotionTranslator, tensor_from_vec};

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

fn time<T>(label: &str, repeats: usize, mut f: impl FnMut() -> T) -> f64 {
    std::hint::black_box(f());
    let mut v = Vec::new();
    for _ in 0..repeats {
        let t = Instant::now();
        std::hint::black_box(f());
        v.push(t.elapsed().as_secs_f64());
    }
    let m = median(v);
    println!("{label:<40} {:>8.2} ms", m * 1e3);
    m
}

fn input(c: usize, h: usize, w: usize, device: &Device) -> Tensor<4> {
    let data: Vec<f32> = (0..c * h * w)
        .map(|i| ((i * 7919) % 2001) as f32 / 1000.0 - 1.0)
        .collect();
    tensor_from_vec(data, [1, c, h, w], device)
}

fn main() {
    let mut args = std::env::args().skip(1);
    let w: usize = args.next().and_then(|a| a.parse().ok()).unwrap_or(256);
    let repeats: usize = args.next().and_then(|a| a.parse().ok()).unwrap_or(5);
    let device = Device::flex();
    let net = MotionTranslator::load(&Checkpoint::fresh(1, None), &device).unwrap();
    let x = input(6, w, w, &device);
    let sync = |t: Tensor<4>| t.into_data();
    time("forward", repeats, || sync(net.forward(x.clone()).unwrap()));
    let (_, e) = net.forward_with_encoder(x.clone()).unwrap();
    let mut total = 0.0;
    for (k, conv) in net.convs.iter().enumerate() {
        let inp = if k == 0 { x.clone() } else { e[k - 1].clone() };
        total += time(&format!("conv{} {:?}", k + 1, inp.dims()), repeats, || {
            sync(conv.forward(inp.clone()))
        });
    }
    for (k, s) in net.enc_spade.iter().enumerate() {
        let h = e[k + 1].clone();
        total += time(&format!("enc spade {k} {:?}", h.dims()), repeats, || {
            sync(s.forward(h.clone(), &x))
        });
    }
    // The decoder at its shapes: dconv k on [1, in_k, s, s], its SPADE on [1, out_k, s, s].
    let mut s = 2 * w / 256;
    for (k, conv) in net.dconvs.iter().enumerate() {
        let c_in = conv.weight.dims()[1];
        let h = input(c_in, s, s, &device);
        total += time(&format!("dconv{} {:?}", k + 1, h.dims()), repeats, || {
            sync(conv.forward(h.clone()))
        });
        if let Some(sp) = net.dec_spade.get(k) {
            let h = input(conv.out_channels(), s, s, &device);
            total += time(&format!("dec spade {k} {:?}", h.dims()), repeats, || {
                sync(sp.forward(h.clone(), &x))
            });
        }
        s *= 2;
    }
    println!("{:<40} {:>8.2} ms", "sum of the parts", total * 1e3);

    // The largest SPADE (the decoder's last, at W/2) in its parts.
    if let Some(sp) = net.dec_spade.last() {
        let s = w / 2;
        let c = sp.mlp_gamma.weight.dims()[0];
        let h = input(c, s, s, &device);
        let cond = model::layers::resize_bilinear(x.clone(), [s, s]);
        time(&format!("  resize cond -> {s}"), repeats, || {
            sync(model::layers::resize_bilinear(x.clone(), [s, s]))
        });
        let actv = sp.mlp_shared.forward_relu(cond.clone());
        time(&format!("  mlp_shared {:?}", cond.dims()), repeats, || {
            sync(sp.mlp_shared.forward_relu(cond.clone()))
        });
        time(&format!("  mlp_gamma {:?}", actv.dims()), repeats, || {
            sync(sp.mlp_gamma.forward(actv.clone()))
        });
        let weight = Tensor::cat(vec![sp.mlp_gamma.weight.val(), sp.mlp_beta.weight.val()], 0);
        time(
            &format!("  gamma+beta fused {:?}", weight.dims()),
            repeats,
            || {
                sync(model::cpu::conv2d(
                    actv.clone(),
                    weight.clone(),
                    None,
                    burn::tensor::ops::ConvOptions::new([1, 1], [1, 1], [1, 1], 1),
                ))
            },
        );
        time("  whole spade", repeats, || sync(sp.forward(h.clone(), &x)));
    }
}
