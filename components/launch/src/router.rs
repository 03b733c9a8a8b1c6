//! `merlin router`: Eclipse Zenoh's router (the zenoh crate in router mode, as `zenohd` runs it,
//! without plugins), the meeting point of a fleet: every robot's gateway and every laptop is a
//! client of it. Its configuration comes from `merlin certs --router`: TLS with mutual
//! authentication and the fleet's access rules ([`crate::access::router`]).
//!
//! Strict by default: every listening endpoint is TLS with mutual authentication and access
//! control on; plain TCP only on loopback, for development, by `--plain-tcp-on-loopback`. Every
//! refusal is written to stderr ([`crate::refusals`]): a connection the TLS layer turned away
//! (no certificate, another authority, expired, not TLS at all), a session with no role, a message
//! the rules denied.

use std::path::PathBuf;
use std::process::ExitCode;
use std::sync::atomic::Ordering;
use std::time::Duration;

use anyhow::{Result, anyhow, bail};
use clap::Args;
use merlin_bus::remote::{ZenohOptions, check_endpoints};
use zenoh::Wait;

/// Options of `merlin router`.
#[derive(Args, Debug, Clone)]
pub struct RouterArgs {
    /// The router's Zenoh configuration (`router.json5` from `merlin certs --router`).
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// Endpoints to listen on (override the file's), e.g. `tls/0.0.0.0:7448`.
    #[arg(long)]
    pub listen: Vec<String>,
    /// Allow plain-TCP endpoints on loopback (127.0.0.1, ::1, localhost) without TLS and access
    /// rules: for development on one machine.
    #[arg(long)]
    pub plain_tcp_on_loopback: bool,
}

/// The configuration `a` asks for, checked: TLS with mutual authentication and access rules on
/// every endpoint, or plain TCP on loopback when allowed. The error names the file and field.
pub fn config(a: &RouterArgs) -> Result<zenoh::Config> {
    let opts = ZenohOptions { config: a.config.clone(), mode: Some("router".into()), listen: a.listen.clone(), connect: Vec::new() };
    let c = opts.to_config().map_err(|e| anyhow!("{e}"))?;
    let file = a.config.as_ref().map_or("the options".to_string(), |p| p.display().to_string());
    if merlin_bus::remote::endpoints(&c, "listen/endpoints").is_empty() {
        bail!("{file}: listen/endpoints: none (give --listen ENDPOINT or a config from `merlin certs --router`)");
    }
    check_endpoints(&c, &file, a.plain_tcp_on_loopback).map_err(|e| anyhow!("{e}"))?;
    Ok(c)
}

/// Runs `merlin router` until SIGINT or SIGTERM.
pub fn run_router(a: &RouterArgs) -> Result<ExitCode> {
    let config = config(a)?;
    let refusals = crate::refusals::install();
    let stop = merlin_bus::node::stop_flag();
    let endpoints = merlin_bus::remote::endpoints(&config, "listen/endpoints").join(", ");
    let session = zenoh::open(config).wait().map_err(|e| anyhow!("cannot start the router: {e}"))?;
    eprintln!("merlin router: {} listening on {endpoints}", session.zid());
    while !stop.load(Ordering::SeqCst) {
        std::thread::sleep(Duration::from_millis(50));
    }
    session.close().wait().map_err(|e| anyhow!("closing the router: {e}"))?;
    eprintln!("merlin router: stopped; {} refusals", refusals.total());
    Ok(ExitCode::SUCCESS)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn args(listen: &str, plain: bool) -> RouterArgs {
        RouterArgs { config: None, listen: vec![listen.into()], plain_tcp_on_loopback: plain }
    }

    #[test]
    fn plain_tcp_only_on_loopback_and_only_when_asked() {
        assert!(config(&args("tcp/127.0.0.1:7448", true)).is_ok());
        let e = config(&args("tcp/127.0.0.1:7448", false)).unwrap_err().to_string();
        assert!(e.contains("listen/endpoints") && e.contains("--plain-tcp-on-loopback"), "{e}");
        assert!(config(&args("tcp/0.0.0.0:7448", true)).is_err(), "every interface is not loopback");
        assert!(config(&args("tcp/192.168.1.2:7448", true)).is_err());
        let e = config(&args("tls/127.0.0.1:7448", true)).unwrap_err().to_string();
        assert!(e.contains("enable_mtls"), "TLS without mutual authentication is refused: {e}");
        let e = config(&RouterArgs { listen: Vec::new(), ..args("tcp/127.0.0.1:1", true) }).unwrap_err().to_string();
        assert!(e.contains("listen/endpoints") && e.contains("[::]"), "Zenoh's default, every interface, is refused: {e}");
        use merlin_bus::remote::on_loopback;
        assert!(on_loopback("tcp/[::1]:7448") && on_loopback("tcp/localhost:1") && !on_loopback("tcp/10.0.0.1:1"));
    }
}
