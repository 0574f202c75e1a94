//! The headless `marionette` binary.
//!
//! - `marionette rig --model MODEL [--json]`: build a model's ragdoll and report it.
//! - `marionette simulate --model M | --scene S --seconds T [--push T:BODY:DEG:NS:DUR]...
//!   [--json]`: run the supervised simulation headless and summarise it.
//! - `marionette pushtest --model M [--controllers ...] [--body pelvis] [--duration 0.2]
//!   [--directions 8] [--plot FILE.svg|png] [--json]`: the largest impulse the character
//!   survives in each direction.
//!
//! - `marionette crowdplot [--criterion target/criterion] [--plot FILE.svg|png]`: the crowd
//!   benches' medians (criterion's) as a table and a plot of frame time against crowd size.
//!
//! Results go to stdout (JSON with `--json`); progress and logs go to stderr.

mod crowd;
mod plot;
mod pushtest;
mod rig;
mod simulate;
mod soak;

use std::process::ExitCode;

use clap::{Parser, Subcommand};

#[derive(Parser)]
#[command(
    name = "marionette",
    version,
    about = "Marionette, headless: rig reports, supervised simulation, push tests, soaks"
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Load a skinned model, build its ragdoll and report bones, bodies, joints and limits.
    Rig(rig::RigArgs),
    /// Run a model or a scene headless with its supervisor and pushes; summarise the run.
    Simulate(simulate::SimulateArgs),
    /// For each direction, the largest push the character survives, with a polar plot.
    Pushtest(pushtest::PushtestArgs),
    /// The crowd benches' medians (from criterion's output) as a table and a plot.
    Crowdplot(crowd::CrowdplotArgs),
    /// A long run of characters pushed at random, falling and stood up again: checks the
    /// world stays finite and no body escapes; reports memory.
    Soak(soak::SoakArgs),
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    let result = match &cli.command {
        Command::Rig(args) => rig::run_rig(args),
        Command::Simulate(args) => simulate::run(args),
        Command::Pushtest(args) => pushtest::run(args),
        Command::Crowdplot(args) => crowd::run(args),
        Command::Soak(args) => soak::run(args),
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e}");
            ExitCode::FAILURE
        }
    }
}
