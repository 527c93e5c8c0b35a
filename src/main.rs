//! Entry point: parse the command line and call the library.

use clap::{Parser, Subcommand};

use amr_planner::config::Config;

#[derive(Parser)]
#[command(
    name = "amr-planner",
    version,
    about = "Battery-aware drive and charge planning for AMRs",
    args_conflicts_with_subcommands = true
)]
struct Cli {
    #[command(subcommand)]
    command: Option<Command>,
    /// With no subcommand, `amr-planner` serves with these flags.
    #[command(flatten)]
    serve: Config,
}

#[derive(Subcommand)]
enum Command {
    /// Run the HTTP service (the default when no subcommand is given).
    Serve(Box<Config>),
    /// Solve one plan request (a JSON file, or - for stdin) and print the result as JSON.
    Solve {
        /// Path of the request, or - for stdin.
        file: String,
    },
    /// Solve one fleet request (a JSON file, or - for stdin) and print the result as JSON.
    FleetSolve {
        /// Path of the request, or - for stdin.
        file: String,
    },
    /// Run a shift in simulated time under each policy (docs/fleet.md §9) and print the
    /// table of their objectives, fades, delays, breaches and revisions.
    SimulateShift {
        /// Path of the scenario (a fleet request with `known_at_s`, `noise`, `replan`), or -.
        file: String,
        /// The seed of the world's energy factors.
        #[arg(long, default_value_t = 1)]
        seed: u64,
        /// Print JSON instead of the table.
        #[arg(long)]
        json: bool,
        /// Run only this policy (replan, static, dispatcher, threshold, hindsight); may be
        /// given more than once. Default: every policy.
        #[arg(long = "policy")]
        policies: Vec<String>,
    },
    /// Run a fitted cell model (docs/model.md §3.4) on a schedule's repeated SOC profile
    /// until a time or a capacity, as BLAST-Lite's `simulate_battery_life` stops, and print
    /// the capacity and the years at the stop as JSON (scripts/cells-compare.sh).
    CellLife {
        /// Path of `{"model", "temperature_c", "schedule", "years", "capacity"}`, or -.
        file: String,
    },
    /// Print the OpenAPI document of the service.
    Openapi,
    /// Read an API key from stdin and print its line for `--api-keys-file` (its SHA-256).
    HashKey,
}

fn main() {
    let cli = Cli::parse();
    let code = match cli.command {
        Some(Command::Solve { file }) => amr_planner::cli::solve_file(&file),
        Some(Command::FleetSolve { file }) => amr_planner::cli::fleet_solve_file(&file),
        Some(Command::CellLife { file }) => amr_planner::cli::cell_life_file(&file),
        Some(Command::SimulateShift {
            file,
            seed,
            json,
            policies,
        }) => amr_planner::cli::simulate_shift_file(&file, seed, json, &policies),
        Some(Command::Openapi) => {
            print!("{}", amr_planner::http::openapi_json());
            0
        }
        Some(Command::HashKey) => amr_planner::cli::hash_key_from_stdin(),
        Some(Command::Serve(config)) => serve(*config),
        None => serve(cli.serve),
    };
    std::process::exit(code);
}

fn serve(config: Config) -> i32 {
    amr_planner::service::init_tracing(config.log_format);
    let runtime = match tokio::runtime::Runtime::new() {
        Ok(rt) => rt,
        Err(e) => {
            eprintln!("cannot start the async runtime: {e}");
            return 1;
        }
    };
    let outcome = runtime.block_on(amr_planner::service::serve(config));
    // Solves past the grace period hold blocking threads; their jobs are requeued
    // on the next start, so do not wait for them.
    runtime.shutdown_timeout(std::time::Duration::from_secs(1));
    match outcome {
        Ok(()) => 0,
        Err(e) => {
            tracing::error!(error = format!("{e:#}"), "the service failed");
            1
        }
    }
}
