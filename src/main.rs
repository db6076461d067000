//! The `gdamp` command line: parses arguments, calls the library, prints.
//! Exit status: 0 on success, 2 on bad input or usage, 1 when some items of a
//! batch failed.

mod cli;

use clap::{Parser, Subcommand};
use std::process::ExitCode;

#[derive(Debug, Parser)]
#[command(name = "gdamp", version, about = "Granular-damper experiments: simulate, render, track, measure power, fit friction", long_about = None)]
struct Cli {
    #[command(subcommand)]
    cmd: Command,
}

#[derive(Debug, Subcommand)]
enum Command {
    /// Run the event-driven simulator of a damper (free decay or shaker).
    Simulate(cli::simulate::Cmd),
    /// List or print the built-in experiment presets.
    Preset(cli::preset::PresetArgs),
    /// Render camera frames of a simulation run.
    Render(cli::render::Cmd),
    /// Find beads and box in frames and link them into trajectories.
    Track(cli::track::Cmd),
    /// Dissipated power from a force and an acceleration record.
    Power(cli::power::Cmd),
    /// Fit the effective friction from a free-decay trajectory.
    FitFriction(cli::fit_friction::Cmd),
    /// What the simulation gets wrong: name the cause, extend the model, measure the gain.
    Diagnose(cli::diagnose::Cmd),
    /// Closed-form design predictions of the seeds.
    Predict(cli::predict::Cmd),
    /// The whole pipeline on data it makes itself, truth beside each figure.
    Demo(cli::demo::Cmd),
    /// Join the tables of `--shard I/N` runs into the one an unsharded run writes.
    Merge(cli::merge::Cmd),
}

/// An error that carries its own exit status (e.g. a batch where some failed).
#[derive(Debug)]
pub struct ExitStatus(pub u8, pub String);

impl std::fmt::Display for ExitStatus {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(&self.1)
    }
}

impl std::error::Error for ExitStatus {}

fn main() -> ExitCode {
    let cli = Cli::parse();
    let result = match cli.cmd {
        Command::Simulate(a) => cli::simulate::run(a),
        Command::Preset(a) => cli::preset::run(a),
        Command::Render(a) => cli::render::run(a),
        Command::Track(a) => cli::track::run(a),
        Command::Power(a) => cli::power::run(a),
        Command::FitFriction(a) => cli::fit_friction::run(a),
        Command::Predict(a) => cli::predict::run(a),
        Command::Diagnose(a) => cli::diagnose::run(a),
        Command::Merge(a) => cli::merge::run(a),
        Command::Demo(a) => cli::demo::run(a),
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(err) => {
            if let Some(status) = err.downcast_ref::<ExitStatus>() {
                eprintln!("gdamp: {}", status.1);
                return ExitCode::from(status.0);
            }
            eprintln!("gdamp: error: {err}");
            let mut source = err.source();
            while let Some(s) = source {
                let text = s.to_string();
                if !err.to_string().contains(&text) {
                    eprintln!("  caused by: {text}");
                }
                source = s.source();
            }
            ExitCode::from(2)
        }
    }
}

#[cfg(test)]
mod tests {
    use clap::CommandFactory;

    /// clap's own consistency checks (they run in debug builds only).
    #[test]
    fn cli_is_consistent() {
        super::Cli::command().debug_assert();
    }

    /// No subcommand has two arguments with one flag name (clap checks this
    /// only in debug builds, and a release build would silently share the
    /// value between them).
    #[test]
    fn flag_names_are_unique_in_every_subcommand() {
        fn check(cmd: &clap::Command, path: &str) {
            let mut seen = std::collections::BTreeMap::new();
            for a in cmd.get_arguments() {
                if let Some(l) = a.get_long() {
                    if let Some(other) = seen.insert(l.to_string(), a.get_id().to_string()) {
                        panic!("{path}: --{l} is both `{other}` and `{}`", a.get_id());
                    }
                }
            }
            for sub in cmd.get_subcommands() {
                check(sub, &format!("{path} {}", sub.get_name()));
            }
        }
        check(&super::Cli::command(), "gdamp");
    }
}
