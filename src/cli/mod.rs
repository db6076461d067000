//! The binary's argument parsing: one module per subcommand, each calling one
//! library function and printing its result.

pub mod demo;
pub mod diagnose;
pub mod diagnose_shaker;
pub mod experiment;
pub mod fit_friction;
pub mod merge;
pub mod power;
pub mod predict;
pub mod preset;
pub mod render;
pub mod simulate;
pub mod track;

/// Parses exactly `N` numbers separated by `sep` (a flag value such as
/// `X,Y,Z` or `A:B`); `form` names the expected form in the message.
pub fn parse_numbers<const N: usize>(s: &str, sep: char, form: &str) -> Result<[f64; N], String> {
    let parts: Vec<&str> = s.split(sep).map(str::trim).collect();
    if parts.len() != N {
        return Err(format!("expected {form}, got `{s}`"));
    }
    let mut v = [0.0; N];
    for (x, p) in v.iter_mut().zip(&parts) {
        *x = p
            .parse::<f64>()
            .map_err(|_| format!("expected {form}: `{p}` is not a number"))?;
    }
    Ok(v)
}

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
