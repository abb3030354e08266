//! Subcommands of the `demcal` binary (a module of the binary, not of the library). Each module
//! parses its flags, calls the library, and prints; `anyhow` lives only here and in `main.rs`.

pub mod bench;
pub mod fit;
pub mod gap;
pub mod run;
pub mod serve;
pub mod slurm;
pub mod worker;
