//! The `starfix` tools end to end, through the real binary: budget, decode, session,
//! simulate, replay, the golden recordings and the package's parts. No starfixd runs here
//! (those tests are in `tests/service/`).

mod support;

mod budget;
mod decode;
mod golden;
mod package;
mod session;
mod simulate_budget;
mod simulate_eop;
mod simulate_protocols;
mod simulate_replay;
