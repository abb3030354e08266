//! Subcommands of the `demcal` binary. Each module parses its flags, calls the library, and
//! prints; `anyhow` lives only here.

pub mod bench;
pub mod fit;
pub mod gap;
pub mod run;
pub mod serve;
pub mod slurm;
pub mod worker;
