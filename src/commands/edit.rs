//! `slr edit`: starts the editor's web server and prints its URL (and opens it with `--open`).

use std::process::ExitCode;

use crate::cli::EditArgs;

/// Serves until Ctrl-C.
pub fn run(args: &EditArgs) -> anyhow::Result<ExitCode> {
    let checkpoint = args
        .checkpoint
        .as_deref()
        .map(crate::commands::locate::checkpoint_file)
        .transpose()?;
    let device = crate::commands::device(&args.device)?;
    let depth = match &args.depth_model {
        Some(dir) => {
            let photo = formats::image_io::open_rgb(&args.image)?;
            let d = crate::commands::depth::estimate(dir, &photo, args.depth_size, &device)?;
            Some(d.to_depth()?)
        }
        None => None,
    };
    crate::commands::check_size_of(args.translator.motion_size, "--motion-size")?;
    let translation = crate::commands::hint_motion::translation(&args.translator, None, &device)?;
    let config = editor::EditorConfig {
        image: args.image.clone(),
        out_dir: args.out.clone(),
        checkpoint,
        addr: std::net::SocketAddr::new(args.host, args.port),
        device,
        depth,
        translation,
    };
    let server = editor::Server::start(&config)?;
    println!(
        "slr edit: open {} (exports go to {}; Ctrl-C stops)",
        server.url(),
        args.out.display()
    );
    if args.open
        && let Err(e) = open::that_detached(server.url())
    {
        // The server is up: a missing browser is not a reason to stop it.
        eprintln!("warning: could not open a browser ({e}); open the address above");
    }
    server.wait();
    Ok(ExitCode::SUCCESS)
}
