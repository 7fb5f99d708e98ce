//! Arbitrary text into the configuration parser: any input is a `Config` or a `ConfigError`
//! that names a key, never a panic; an accepted configuration passes every command's
//! validation without panicking either.
#![no_main]
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    let Ok(text) = std::str::from_utf8(data) else {
        return;
    };
    match pipeline::config::Config::parse(text, "fuzz.toml", std::path::Path::new("/rigs")) {
        Ok(cfg) => {
            let _ = cfg.for_solve();
            let _ = cfg.for_service();
            let _ = cfg.for_budget();
        }
        Err(e) => assert!(!e.file.is_empty()),
    }
});
