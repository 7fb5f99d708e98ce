//! `starfixd`: the service.

fn main() -> std::process::ExitCode {
    eprintln!("starfixd: not built yet");
    std::process::ExitCode::from(1)
}
