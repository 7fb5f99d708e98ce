//! starfix's service and tools: sources, the clock model, the fusion task, publishers,
//! configuration and the command-line entry points. The only crate that does I/O.

pub mod clock;
pub mod cmd;
pub mod config;
pub mod decoders;
pub mod exit;
pub mod fixout;
pub mod logging;
pub mod pipeline;
pub mod plot;
pub mod publish;
pub mod recording;
pub mod service;
pub mod sim;
pub mod sources;
pub mod systemd;
pub mod timefmt;
