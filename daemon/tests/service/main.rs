//! starfixd end to end: each test starts the real service (over pseudo-terminals or
//! replayed recordings) and talks to it as a client, a terminal (`starfix monitor`) or a
//! pipe would.
//!
//! Two more test binaries live in this directory and share [`support`]: `service_soak`
//! (`soak.rs`, ignored by default: minutes each, release builds) and `mqtt_broker`
//! (`mqtt_broker.rs` and `mqtt/`: an embedded rumqttd, and mosquitto where installed); both
//! are named in daemon/Cargo.toml.

mod support;

mod cli;
mod clients;
mod demo;
mod logs;
mod monitor_pipe;
mod reload;
mod schema;
mod serial;
mod session;
mod version;
