//! The `continuum` command-line tool: launch supervisor and offline subcommands.
pub mod shoulder;
