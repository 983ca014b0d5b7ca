//! STUB — placeholder for `continuum shoulder <ik|fk|jacobian|forces>`, written in another worktree.
//!
//! This file only exists so that the `continuum` binary's wiring compiles; it is replaced wholesale by the real
//! implementation at merge time (take the other branch's version).

/// The `continuum shoulder` subcommands (STUB: one dummy variant).
#[derive(Debug, clap::Subcommand)]
pub enum ShoulderCommand {
    /// STUB: does nothing; the real subcommands (ik, fk, jacobian, forces) replace it.
    Stub,
}

/// Run a `continuum shoulder` subcommand, printing JSON if `json` (STUB: prints a notice).
pub fn run(cmd: &ShoulderCommand, json: bool) -> anyhow::Result<()> {
    match cmd {
        ShoulderCommand::Stub => {
            if json {
                println!("{{\"stub\":true}}");
            } else {
                println!("continuum shoulder: stub (not implemented in this build)");
            }
            Ok(())
        }
    }
}
