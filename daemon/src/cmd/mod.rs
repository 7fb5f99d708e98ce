//! The `starfix` subcommands, one module each: `Args` (clap) and `run`.

pub mod budget;
pub mod decode;
pub mod monitor;
pub mod pipe;
pub mod replay;
pub mod session;
pub mod simulate;
pub mod solve;
