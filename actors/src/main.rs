//! The `sayzen` binary.

use std::process::ExitCode;

use clap::Parser;

fn main() -> ExitCode {
    // A closed pipe (`sayzen inspect … | head`) ends the process quietly, as it does for
    // other command-line tools, instead of a panic on the next print.
    // SAFETY: restoring the default disposition of one signal at start-up, before any
    // thread exists.
    unsafe {
        libc::signal(libc::SIGPIPE, libc::SIG_DFL);
    }
    // The planner's forward and the skills' networks allocate large buffers on every
    // call (a step's logits alone are 12 MB); glibc handed freed ones back to the kernel
    // and every call faulted fresh zeroed pages in again: the kernel's page clearing was
    // 23% of a dev-suite eval's samples. Keep freed memory for reuse, as training does.
    sayzen_skills::train::keep_freed_memory();
    // Logs on stderr, coloured only when stderr is a terminal.
    tracing_subscriber::fmt()
        .with_writer(std::io::stderr)
        .with_ansi(std::io::IsTerminal::is_terminal(&std::io::stderr()))
        .with_env_filter(
            tracing_subscriber::EnvFilter::try_from_default_env()
                .unwrap_or_else(|_| tracing_subscriber::EnvFilter::new("warn,sayzen=info")),
        )
        .init();
    let cli = sayzen::cmd::Cli::parse();
    // candle reads its thread count from the environment; set before any thread exists
    // (the runtime below), and only where the user has not.
    if let Some(n) = cli.candle_threads() {
        if std::env::var_os("RAYON_NUM_THREADS").is_none() {
            std::env::set_var("RAYON_NUM_THREADS", n.to_string());
        }
    }
    let rt = match tokio::runtime::Builder::new_multi_thread()
        .enable_all()
        .build()
    {
        Ok(rt) => rt,
        Err(e) => {
            eprintln!("error: cannot start the async runtime: {e}");
            return ExitCode::from(3);
        }
    };
    rt.block_on(sayzen::cmd::main(cli))
}
