//! The `starfix` subcommands, one module each: `Args` (clap) and `run`.

pub mod budget;
pub mod decode;
pub mod replay;
pub mod session;
pub mod simulate;
pub mod solve;
