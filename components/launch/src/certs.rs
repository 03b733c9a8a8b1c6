//! `merlin certs`: a certificate authority and certificates for Zenoh over TLS with mutual
//! authentication, and the Zenoh configurations that use them: the robot's (listening on TLS
//! only, every peer authenticated by its certificate, access control by the certificate's
//! common name, everything denied by default), the operator's (may send goals, e-stops and teleop
//! commands) and the monitor's (may subscribe to the robot's data and nothing more). With
//! `--router`, a fleet's: the router's (listening, the fleet's rules), and per robot a robot's and
//! an operator's client configuration, and the monitor's ([`crate::access`]).
//!
//! For tests and a first setup; a fleet's real certificates come from its own authority. The
//! authority's key is written too (`ca-key.pem`, mode 0600), to sign more certificates later.

use std::path::{Path, PathBuf};
use std::process::ExitCode;

use anyhow::{Context, Result, anyhow, bail};
use clap::Args;
use rcgen::{BasicConstraints, CertificateParams, DnType, ExtendedKeyUsagePurpose, IsCa, Issuer, KeyPair, KeyUsagePurpose, SanType};
use serde_json::{Value, json};

/// Options of `merlin certs`.
#[derive(Args, Debug, Clone)]
pub struct CertsArgs {
    /// Directory to write the certificates, keys and Zenoh configurations into.
    #[arg(long, default_value = "config/certs")]
    pub out: PathBuf,
    /// The robot's TLS endpoint: where its gateway listens and the laptops connect.
    #[arg(long, default_value = "tls/127.0.0.1:7447")]
    pub endpoint: String,
    /// The robot id whose keys (`merlin/<robot>/...`) the access rules name.
    #[arg(long, default_value = "merlin", value_parser = merlin_interfaces::robot_id_arg)]
    pub robot_id: String,
    /// More host names or IP addresses the robot's certificate is valid for (it always is for
    /// localhost and 127.0.0.1).
    #[arg(long)]
    pub san: Vec<String>,
    /// More client certificates, by common name, with no rights at all (what a stranger with a
    /// certificate of the same authority gets: nothing).
    #[arg(long)]
    pub extra: Vec<String>,
    /// Certificates that expired yesterday, by common name, with no rights (to see them refused).
    #[arg(long)]
    pub expired: Vec<String>,
    /// A fleet behind a router: the router's certificate and configuration (listening on
    /// `--endpoint`, TLS with mutual authentication, the fleet's access rules), and for each of
    /// `--robots` a robot's and an operator's certificate and client configuration
    /// (`robot-<id>`, `operator-<id>`), and the monitor's.
    #[arg(long)]
    pub router: bool,
    /// The fleet's robot ids, comma-separated (default: `--robot-id`), with `--router`.
    #[arg(long, value_delimiter = ',', value_parser = merlin_interfaces::robot_id_arg)]
    pub robots: Vec<String>,
    /// Days the certificates are valid.
    #[arg(long, default_value_t = 365)]
    pub days: u32,
    /// Overwrite files that exist.
    #[arg(long)]
    pub force: bool,
}

use crate::access::{self, MONITOR, OPERATOR, ROBOT, ROUTER};

impl CertsArgs {
    /// A test fleet's certificates in `out` (overwritten): a router on `endpoint` and `robots`,
    /// valid two days.
    pub fn test_fleet(out: PathBuf, endpoint: &str, robots: &[String]) -> Self {
        Self {
            out,
            endpoint: endpoint.to_string(),
            robot_id: robots.first().cloned().unwrap_or_else(|| "merlin".into()),
            san: Vec::new(),
            extra: Vec::new(),
            expired: Vec::new(),
            router: true,
            robots: robots.to_vec(),
            days: 2,
            force: true,
        }
    }

    /// The fleet's robot ids (`--robots`, or `--robot-id` alone).
    pub fn fleet(&self) -> Vec<String> {
        if self.robots.is_empty() { vec![self.robot_id.clone()] } else { self.robots.clone() }
    }
}

fn write(path: &Path, text: &str, secret: bool, force: bool) -> Result<()> {
    if path.exists() && !force {
        bail!("{}: exists (--force overwrites)", path.display());
    }
    std::fs::write(path, text).with_context(|| format!("{}: cannot write", path.display()))?;
    if secret {
        use std::os::unix::fs::PermissionsExt;
        std::fs::set_permissions(path, std::fs::Permissions::from_mode(0o600))
            .with_context(|| format!("{}: cannot make it private", path.display()))?;
    }
    Ok(())
}

fn params(common_name: &str, sans: Vec<String>, days: u32) -> Result<CertificateParams> {
    let mut p = CertificateParams::new(Vec::<String>::new())?;
    p.distinguished_name.push(DnType::CommonName, common_name);
    p.distinguished_name.push(DnType::OrganizationName, "merlin");
    for s in sans {
        p.subject_alt_names.push(match s.parse::<std::net::IpAddr>() {
            Ok(ip) => SanType::IpAddress(ip),
            Err(_) => SanType::DnsName(s.try_into().map_err(|e| anyhow!("--san: {e}"))?),
        });
    }
    // valid from yesterday: a peer whose clock is a little behind still accepts it
    let now = time::OffsetDateTime::now_utc();
    p.not_before = now - time::Duration::days(1);
    p.not_after = now + time::Duration::days(i64::from(days));
    Ok(p)
}

/// The Zenoh TLS settings of a role: its own certificate and key for both sides of a link, the
/// authority every peer's certificate must be signed by, mutual authentication on.
fn tls(dir: &Path, role: &str) -> Value {
    let p = |f: String| dir.join(f).display().to_string();
    json!({
        "root_ca_certificate": p("ca.pem".into()),
        "listen_certificate": p(format!("{role}.pem")),
        "listen_private_key": p(format!("{role}-key.pem")),
        "connect_certificate": p(format!("{role}.pem")),
        "connect_private_key": p(format!("{role}-key.pem")),
        "enable_mtls": true,
        "verify_name_on_connect": true,
    })
}

/// A listener's Zenoh configuration (the robot's peer, or the fleet's router) with its access
/// rules; or a client's, connecting to `endpoint`.
fn zenoh_config(dir: &Path, role: &str, endpoint: &str, listens: Option<(&str, Value)>) -> Value {
    let mut c = json!({
        "mode": "client",
        "scouting": { "multicast": { "enabled": false } },
        "transport": { "link": { "tls": tls(dir, role) } },
    });
    match listens {
        Some((mode, rules)) => {
            c["mode"] = json!(mode);
            c["listen"] = json!({ "endpoints": [endpoint] });
            c["access_control"] = rules;
        }
        None => c["connect"] = json!({ "endpoints": [endpoint] }),
    }
    c
}

/// A certificate to make: its common name, its subject alternative names, how it is dated.
struct Cert {
    name: String,
    sans: Vec<String>,
    expired: bool,
}

impl Cert {
    fn client(name: impl Into<String>) -> Self {
        Self { name: name.into(), sans: Vec::new(), expired: false }
    }
}

/// The certificates of the layout asked for: the listener's first (the robot's, or the router's
/// with `--router`), then the clients with rights, then `--extra` and `--expired`.
fn layout(a: &CertsArgs, host: &str) -> Result<Vec<Cert>> {
    let mut sans = vec!["localhost".to_string(), "127.0.0.1".to_string()];
    sans.extend(a.san.iter().cloned());
    if !host.is_empty() && !sans.iter().any(|s| s == host) {
        sans.push(host.to_string());
    }
    let mut certs = vec![Cert { name: if a.router { ROUTER } else { ROBOT }.into(), sans, expired: false }];
    if a.router {
        for r in &a.fleet() {
            certs.extend([Cert::client(access::fleet_robot(r)), Cert::client(access::fleet_operator(r))]);
        }
        certs.push(Cert::client(MONITOR));
    } else {
        certs.extend([Cert::client(OPERATOR), Cert::client(MONITOR)]);
    }
    for (names, expired) in [(&a.extra, false), (&a.expired, true)] {
        for e in names {
            let plain =
                !e.is_empty() && e.len() <= 64 && e.chars().all(|c| c.is_ascii_lowercase() || c.is_ascii_digit() || c == '_' || c == '-');
            let flag = if expired { "--expired" } else { "--extra" };
            if !plain || e == "ca" || certs.iter().any(|c| &c.name == e) {
                bail!("{flag}: {e:?} is taken or not a plain name (a-z, 0-9, _, -)");
            }
            certs.push(Cert { name: e.clone(), sans: Vec::new(), expired });
        }
    }
    Ok(certs)
}

/// Runs `merlin certs`.
pub fn run_certs(a: &CertsArgs) -> Result<ExitCode> {
    if !a.endpoint.starts_with("tls/") {
        bail!("--endpoint: {:?} is not a TLS endpoint (tls/HOST:PORT)", a.endpoint);
    }
    if a.days == 0 {
        bail!("--days: must be at least 1");
    }
    if !a.robots.is_empty() && !a.router {
        bail!("--robots: names a fleet's robots, for --router (one robot: --robot-id)");
    }
    let host = a.endpoint.trim_start_matches("tls/").rsplit_once(':').map_or("", |(h, _)| h).trim_matches(['[', ']']).to_string();
    let certs = layout(a, &host)?;
    std::fs::create_dir_all(&a.out).with_context(|| format!("{}: cannot create", a.out.display()))?;
    let dir = std::fs::canonicalize(&a.out).with_context(|| format!("{}: cannot resolve", a.out.display()))?;
    let ca_key = KeyPair::generate()?;
    let mut ca = params("merlin test CA", Vec::new(), a.days)?;
    ca.is_ca = IsCa::Ca(BasicConstraints::Unconstrained);
    ca.key_usages = vec![KeyUsagePurpose::KeyCertSign, KeyUsagePurpose::CrlSign, KeyUsagePurpose::DigitalSignature];
    // an expired certificate must have been valid once under this authority
    ca.not_before = time::OffsetDateTime::now_utc() - time::Duration::days(30);
    let ca_cert = ca.self_signed(&ca_key)?;
    write(&dir.join("ca.pem"), &ca_cert.pem(), false, a.force)?;
    write(&dir.join("ca-key.pem"), &ca_key.serialize_pem(), true, a.force)?;
    let issuer = Issuer::new(ca, ca_key);
    for (i, c) in certs.iter().enumerate() {
        let mut p = params(&c.name, c.sans.clone(), a.days)?;
        if c.expired {
            let now = time::OffsetDateTime::now_utc();
            (p.not_before, p.not_after) = (now - time::Duration::days(10), now - time::Duration::days(1));
        }
        p.key_usages = vec![KeyUsagePurpose::DigitalSignature, KeyUsagePurpose::KeyEncipherment];
        p.extended_key_usages = vec![ExtendedKeyUsagePurpose::ServerAuth, ExtendedKeyUsagePurpose::ClientAuth];
        let key = KeyPair::generate()?;
        let cert = p.signed_by(&key, &issuer)?;
        write(&dir.join(format!("{}.pem", c.name)), &cert.pem(), false, a.force)?;
        write(&dir.join(format!("{}-key.pem", c.name)), &key.serialize_pem(), true, a.force)?;
        let listens =
            (i == 0).then(|| if a.router { ("router", access::router(&a.fleet())) } else { ("peer", access::robot(&a.robot_id)) });
        let config = zenoh_config(&dir, &c.name, &a.endpoint, listens);
        write(&dir.join(format!("{}.json5", c.name)), &serde_json::to_string_pretty(&config)?, false, a.force)?;
    }
    let names = |ext: &str| certs.iter().map(|c| format!("{}.{ext}", c.name)).collect::<Vec<_>>().join(", ");
    println!("merlin certs: {} signed by {}; Zenoh configurations {}", names("pem"), dir.join("ca.pem").display(), names("json5"));
    Ok(ExitCode::SUCCESS)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn certificates_and_configs_are_written_and_keys_are_private() {
        let dir = std::env::temp_dir().join(format!("merlin-certs-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        let a = CertsArgs {
            out: dir.clone(),
            endpoint: "tls/127.0.0.1:7447".into(),
            robot_id: "rover7".into(),
            san: vec!["rover7.local".into()],
            extra: vec!["stranger".into()],
            expired: vec!["old".into()],
            router: false,
            robots: Vec::new(),
            days: 30,
            force: false,
        };
        run_certs(&a).unwrap();
        for f in ["ca.pem", "robot.pem", "operator.pem", "monitor.pem", "stranger.pem", "robot.json5", "monitor.json5"] {
            assert!(dir.join(f).exists(), "{f}");
        }
        use std::os::unix::fs::PermissionsExt;
        let mode = std::fs::metadata(dir.join("operator-key.pem")).unwrap().permissions().mode() & 0o777;
        assert_eq!(mode, 0o600, "a private key is readable by its owner only");
        let robot: Value = serde_json::from_str(&std::fs::read_to_string(dir.join("robot.json5")).unwrap()).unwrap();
        assert_eq!(robot["access_control"]["default_permission"], "deny");
        assert_eq!(robot["listen"]["endpoints"][0], "tls/127.0.0.1:7447");
        assert_eq!(robot["transport"]["link"]["tls"]["enable_mtls"], true);
        let monitor: Value = serde_json::from_str(&std::fs::read_to_string(dir.join("monitor.json5")).unwrap()).unwrap();
        assert_eq!(monitor["connect"]["endpoints"][0], "tls/127.0.0.1:7447");
        // the monitor's policy has no rule that lets a put in
        let policies = robot["access_control"]["policies"].as_array().unwrap();
        let monitor_rules = &policies.iter().find(|p| p["id"] == "monitor").unwrap()["rules"];
        assert!(!monitor_rules.as_array().unwrap().iter().any(|r| r == "command-in"));
        // written once: a second run refuses to overwrite
        assert!(run_certs(&a).unwrap_err().to_string().contains("exists"));
        assert!(run_certs(&CertsArgs { endpoint: "tcp/127.0.0.1:1".into(), ..a.clone() }).is_err());
        assert!(run_certs(&CertsArgs { extra: vec!["monitor".into()], force: true, ..a.clone() }).is_err(), "a taken name");
        assert!(run_certs(&CertsArgs { robots: vec!["b".into()], force: true, ..a.clone() }).is_err(), "--robots without --router");
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn the_shipped_robot_config_listens_on_tls_with_the_robots_access_rules() {
        let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../config/zenoh/robot.json5");
        let c = zenoh::Config::from_file(&path).unwrap();
        let get = |k: &str| -> Value { serde_json::from_str(&c.get_json(k).unwrap()).unwrap() };
        let text: String = std::fs::read_to_string(&path).unwrap().lines().filter(|l| !l.starts_with("//")).collect();
        let shipped: Value = serde_json::from_str(&text).unwrap();
        assert_eq!(shipped["access_control"], access::robot("merlin"), "config/zenoh/robot.json5 is access::robot(\"merlin\")");
        assert_eq!(get("transport/link/tls/enable_mtls"), json!(true));
        merlin_bus::remote::check_endpoints(&c, "robot.json5", false).unwrap();
        assert_eq!(merlin_bus::remote::endpoints(&c, "listen/endpoints"), ["tls/127.0.0.1:7447"]);
    }

    #[test]
    fn a_fleet_gets_a_router_and_a_robot_and_an_operator_per_robot() {
        let dir = std::env::temp_dir().join(format!("merlin-certs-fleet-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        let a = CertsArgs {
            out: dir.clone(),
            endpoint: "tls/127.0.0.1:7448".into(),
            robot_id: "merlin".into(),
            san: Vec::new(),
            extra: Vec::new(),
            expired: Vec::new(),
            router: true,
            robots: vec!["a".into(), "b".into()],
            days: 30,
            force: false,
        };
        run_certs(&a).unwrap();
        let read = |f: &str| -> Value { serde_json::from_str(&std::fs::read_to_string(dir.join(f)).unwrap()).unwrap() };
        let router = read("router.json5");
        assert_eq!(router["mode"], "router");
        assert_eq!(router["listen"]["endpoints"][0], "tls/127.0.0.1:7448");
        let subjects: Vec<&str> =
            router["access_control"]["subjects"].as_array().unwrap().iter().map(|s| s["id"].as_str().unwrap()).collect();
        assert_eq!(subjects, ["monitor", "robot-a", "operator-a", "robot-b", "operator-b"]);
        for client in ["robot-a", "operator-b", "monitor"] {
            let c = read(&format!("{client}.json5"));
            assert_eq!(
                (c["mode"].as_str(), c["connect"]["endpoints"][0].as_str()),
                (Some("client"), Some("tls/127.0.0.1:7448")),
                "{client}"
            );
            assert!(c.get("access_control").is_none());
        }
        assert!(!dir.join("robot.pem").exists() && !dir.join("operator.pem").exists());
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
