//! Entry point: parse the command line and call the library.

use clap::{Parser, Subcommand};

#[derive(Parser)]
#[command(
    name = "amr-planner",
    version,
    about = "Battery-aware drive and charge planning for AMRs"
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Solve one plan request (a JSON file, or - for stdin) and print the result as JSON.
    Solve {
        /// Path of the request, or - for stdin.
        file: String,
    },
}

fn main() {
    let cli = Cli::parse();
    let code = match cli.command {
        Command::Solve { file } => amr_planner::cli::solve_file(&file),
    };
    std::process::exit(code);
}
