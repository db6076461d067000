//! The binary's argument parsing: one module per subcommand, each calling one
//! library function and printing its result.

pub mod experiment;
pub mod fit_friction;
pub mod power;
pub mod predict;
pub mod preset;
pub mod render;
pub mod simulate;
pub mod track;

/// Prints `value` as exactly one JSON object on stdout.
pub fn print_json<T: serde::Serialize>(value: &T) -> anyhow::Result<()> {
    use std::io::Write;
    let text = serde_json::to_string_pretty(value)?;
    let mut out = std::io::stdout().lock();
    // A closed pipe (`gdamp ... | head`) is not an error worth a panic.
    match writeln!(out, "{text}") {
        Err(e) if e.kind() == std::io::ErrorKind::BrokenPipe => Ok(()),
        other => Ok(other?),
    }
}
