//! `slr flow`: the forward optical flow between two frames with RAFT.

use std::process::ExitCode;

use sim::VizOptions;

use crate::cli::FlowArgs;
use crate::commands::motion::check_output;

/// Runs `slr flow`.
pub fn run(args: &FlowArgs) -> anyhow::Result<ExitCode> {
    check_output(&args.out, &["flo", "npy"], "--out")?;
    if let Some(v) = &args.viz {
        check_output(v, &["png"], "--viz")?;
    }
    if args.iters == 0 {
        anyhow::bail!("--iters must be at least 1");
    }
    let [a_path, b_path] = &args.frames[..] else {
        anyhow::bail!("--frames takes two frames, A B");
    };
    let a = formats::image_io::open_rgb(a_path)?;
    let b = formats::image_io::open_rgb(b_path)?;
    if a.dimensions() != b.dimensions() {
        anyhow::bail!(
            "{}: {}x{}, but {} is {}x{}: the frames must have the same size",
            b_path.display(),
            b.width(),
            b.height(),
            a_path.display(),
            a.width(),
            a.height()
        );
    }
    let device = crate::commands::device(&args.device)?;
    let raft = model::flow::Raft::open(&args.flow_model, &device)?;
    let spinner = crate::progress::spinner("estimating flow");
    let flow = infer::estimate_flow(&raft, &a, &b, args.iters, &device)?;
    spinner.finish_and_clear();
    sim::write_flow(&args.out, &flow)?;
    if let Some(viz) = &args.viz {
        let opts = VizOptions::arrows_for(flow.width(), flow.height());
        sim::save_flow_png(viz, &flow, Some(&a), None, &opts)?;
    }
    println!(
        "wrote {} ({}x{}, {} updates, mean {:.3} px, max {:.3} px){}",
        args.out.display(),
        flow.width(),
        flow.height(),
        args.iters,
        flow.mean_speed(None),
        flow.max_speed(),
        args.viz
            .as_ref()
            .map(|v| format!(" and {}", v.display()))
            .unwrap_or_default()
    );
    Ok(ExitCode::SUCCESS)
}
