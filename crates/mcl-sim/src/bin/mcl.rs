//! `mcl`: the command-line program of robust-mcl. Run `mcl --help` for the commands.

use clap::{Parser, Subcommand};
use mcl_sim::experiments::{self, ExperimentArgs, ExperimentName};
use std::process::ExitCode;

/// Robust Monte Carlo localisation (Thrun, Fox, Burgard, Dellaert 2001): the article's experiments, and
/// localisation on real robot logs.
#[derive(Parser, Debug)]
#[command(name = "mcl", version = concat!(env!("CARGO_PKG_VERSION"), " (", env!("MCL_GIT_REVISION"), ")"), about, long_about = None)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand, Debug)]
enum Command {
    /// Run one of the article's experiments; results go to target/experiments/NAME/ (CSV, figure, summary.md,
    /// manifest.json). Interrupted runs resume where they stopped.
    Experiment {
        /// The experiment
        #[arg(value_enum)]
        name: ExperimentName,
        #[command(flatten)]
        args: ExperimentArgs,
        /// Data folder of the real-data experiments (real-*), laid out like the repository's data/ [default:
        /// $MCL_DATA_DIR, else the copy of the repository's data/ built into mcl]
        #[arg(long)]
        data: Option<std::path::PathBuf>,
    },
    Localize(mcl_sim::commands::LocalizeArgs),
    Evaluate(mcl_sim::commands::EvaluateArgs),
    Map(mcl_sim::commands::MapArgs),
    Tree(mcl_sim::commands::TreeArgs),
    Convert(mcl_sim::commands::ConvertArgs),
    Render(mcl_sim::commands::RenderArgs),
    /// Draw the particle set of one simulated run after chosen steps (the article's Figs. 4, 6, 11, 14): PNGs of
    /// the map or landmark arena, particles, estimate and true pose, and errors.csv.
    Snapshot(mcl_sim::snapshot::SnapshotArgs),
}

fn main() -> ExitCode {
    // Negative numbers are values, not flags (`--seed -1` is then an invalid value, not an "unexpected argument").
    let mut cmd = <Cli as clap::CommandFactory>::command().mut_subcommands(|c| c.allow_negative_numbers(true));
    let matches = cmd.get_matches_mut();
    let cli = <Cli as clap::FromArgMatches>::from_arg_matches(&matches).unwrap_or_else(|e| e.format(&mut cmd).exit());
    // A malformed MCL_LIMITS is refused by every command, whether or not it checks a limit.
    let result = mcl_localizer::limits::current().map_err(anyhow::Error::from).and_then(|_| match cli.command {
        Command::Experiment { name, args, data } => {
            if let Some(d) = data {
                mcl_sim::datasets::set_data_dir(d);
            }
            experiments::run_named(name, &args)
        }
        Command::Localize(args) => mcl_sim::commands::localize(&args),
        Command::Evaluate(args) => mcl_sim::commands::evaluate(&args).map(|_| ()),
        Command::Map(args) => mcl_sim::commands::map(&args),
        Command::Tree(args) => mcl_sim::commands::tree(&args),
        Command::Convert(args) => mcl_sim::commands::convert(&args),
        Command::Render(args) => mcl_sim::commands::render(&args),
        Command::Snapshot(args) => mcl_sim::snapshot::run(&args),
    });
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e:#}");
            ExitCode::FAILURE
        }
    }
}
