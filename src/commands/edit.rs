//! `slr edit`: starts the editor's web server and prints its URL.

use std::process::ExitCode;

use crate::cli::EditArgs;

/// Serves until Ctrl-C.
pub fn run(args: &EditArgs) -> anyhow::Result<ExitCode> {
    let config = editor::EditorConfig {
        image: args.image.clone(),
        out_dir: args.out.clone(),
        checkpoint: args.checkpoint.clone(),
        addr: std::net::SocketAddr::new(args.host, args.port),
    };
    let server = editor::Server::start(&config)?;
    println!(
        "slr edit: open {} (exports go to {}; Ctrl-C stops)",
        server.url(),
        args.out.display()
    );
    server.wait();
    Ok(ExitCode::SUCCESS)
}
