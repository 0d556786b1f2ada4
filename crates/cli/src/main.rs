//! `cutmap`: the command line. Argument parsing and glue only; the work is in the
//! libraries (`cutmap-core`, `cutmap-io`, `cutmap-sim`).

#![forbid(unsafe_code)]

/// `println!` that does not panic on a closed stdout (`cutmap … | head`): what is printed
/// is a summary, the job's outputs are its folder, so a reader that stops reading does not
/// stop the job. (Rust ignores SIGPIPE, and `println!` panics on the EPIPE it then gets.)
macro_rules! outln {
    ($($t:tt)*) => {{
        use std::io::Write as _;
        let _ = writeln!(std::io::stdout(), $($t)*);
    }};
}

mod args;
mod companion;
mod compare;
mod demo;
mod demo_summary;
mod detect;
mod fit;
mod outputs;
mod paper_basis;
mod plan;
mod prepare;
mod report;
mod report_folder;
mod simulate;

use std::process::ExitCode;

use clap::Parser;

fn main() -> ExitCode {
    let cli = args::Cli::parse();
    cutmap_io::set_memory_limit(cli.memory_limit.saturating_mul(1 << 20));
    let result = match cli.command {
        args::Command::Detect(a) => detect::run(&a).map(|_| ()),
        args::Command::Plan(a) => plan::run(&a),
        args::Command::Demo(a) => demo::run(&a),
        args::Command::Simulate(a) => simulate::run(&a),
        args::Command::Fit(a) => fit::run(&a),
        args::Command::Compare(a) => compare::run(&a),
        args::Command::Report(a) => report::run(&a),
        args::Command::Live(a) => companion::run("cutmap-live", &a),
        args::Command::Office(a) => companion::run("cutmap-office", &a),
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("cutmap: error: {}", cutmap_io::error_text(e.as_ref()));
            ExitCode::from(1)
        }
    }
}
