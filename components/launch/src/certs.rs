//! `merlin certs`: a certificate authority and certificates for Zenoh over TLS with mutual
//! authentication, and the Zenoh configurations that use them: the robot's (listening on TLS
//! only, every peer authenticated by its certificate, access control by the certificate's
//! common name, everything denied by default), the operator's (may send goals, e-stops and teleop
//! commands) and the monitor's (may subscribe to the robot's data and nothing more).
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
    /// Days the certificates are valid.
    #[arg(long, default_value_t = 365)]
    pub days: u32,
    /// Overwrite files that exist.
    #[arg(long)]
    pub force: bool,
}

/// The roles with rights, by certificate common name.
pub const OPERATOR: &str = "operator";
/// See [`OPERATOR`].
pub const MONITOR: &str = "monitor";
/// The robot's own certificate's common name.
pub const ROBOT: &str = "robot";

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

/// The robot's access control: a monitor may subscribe to the robot's keys and receive what is
/// published there; an operator may also put goals, teleop commands and e-stops; anyone else, nothing.
pub fn access_control(robot_id: &str) -> Value {
    let all = format!("merlin/{robot_id}/**");
    json!({
        "enabled": true,
        "default_permission": "deny",
        "rules": [
            { "id": "data-out", "messages": ["put", "delete"], "flows": ["egress"], "permission": "allow", "key_exprs": [all] },
            { "id": "subscribe", "messages": ["declare_subscriber"], "flows": ["ingress", "egress"], "permission": "allow", "key_exprs": [all] },
            // a late joiner asks for the last map, trajectory or status; the robot answers
            { "id": "query-in", "messages": ["query"], "flows": ["ingress"], "permission": "allow", "key_exprs": [all] },
            { "id": "reply-out", "messages": ["reply", "declare_queryable"], "flows": ["egress"], "permission": "allow", "key_exprs": [all] },
            {
                "id": "command-in", "messages": ["put"], "flows": ["ingress"], "permission": "allow",
                "key_exprs": [format!("merlin/{robot_id}/goal"), format!("merlin/{robot_id}/teleop"), format!("merlin/{robot_id}/estop")],
            },
        ],
        "subjects": [
            { "id": "operator", "cert_common_names": [OPERATOR] },
            { "id": "monitor", "cert_common_names": [MONITOR] },
        ],
        "policies": [
            { "id": "operator", "rules": ["data-out", "subscribe", "query-in", "reply-out", "command-in"], "subjects": ["operator"] },
            { "id": "monitor", "rules": ["data-out", "subscribe", "query-in", "reply-out"], "subjects": ["monitor"] },
        ],
    })
}

fn zenoh_config(dir: &Path, role: &str, endpoint: &str, robot_id: Option<&str>) -> Value {
    let mut c = json!({
        "mode": if robot_id.is_some() { "peer" } else { "client" },
        "scouting": { "multicast": { "enabled": false } },
        "transport": { "link": { "tls": tls(dir, role) } },
    });
    match robot_id {
        Some(id) => {
            c["listen"] = json!({ "endpoints": [endpoint] });
            c["access_control"] = access_control(id);
        }
        None => c["connect"] = json!({ "endpoints": [endpoint] }),
    }
    c
}

/// Runs `merlin certs`.
pub fn run_certs(a: &CertsArgs) -> Result<ExitCode> {
    if !a.endpoint.starts_with("tls/") {
        bail!("--endpoint: {:?} is not a TLS endpoint (tls/HOST:PORT)", a.endpoint);
    }
    if a.days == 0 {
        bail!("--days: must be at least 1");
    }
    for e in &a.extra {
        if [OPERATOR, MONITOR, ROBOT, "ca"].contains(&e.as_str()) || e.is_empty() || e.contains('/') {
            bail!("--extra: {e:?} is taken or not a plain name");
        }
    }
    std::fs::create_dir_all(&a.out).with_context(|| format!("{}: cannot create", a.out.display()))?;
    let dir = std::fs::canonicalize(&a.out).with_context(|| format!("{}: cannot resolve", a.out.display()))?;
    let ca_key = KeyPair::generate()?;
    let mut ca = params("merlin test CA", Vec::new(), a.days)?;
    ca.is_ca = IsCa::Ca(BasicConstraints::Unconstrained);
    ca.key_usages = vec![KeyUsagePurpose::KeyCertSign, KeyUsagePurpose::CrlSign, KeyUsagePurpose::DigitalSignature];
    let ca_cert = ca.self_signed(&ca_key)?;
    write(&dir.join("ca.pem"), &ca_cert.pem(), false, a.force)?;
    write(&dir.join("ca-key.pem"), &ca_key.serialize_pem(), true, a.force)?;
    let issuer = Issuer::new(ca, ca_key);
    let host = a.endpoint.trim_start_matches("tls/").rsplit_once(':').map_or("", |(h, _)| h).trim_matches(['[', ']']).to_string();
    let mut roles: Vec<(String, Vec<String>)> = vec![(ROBOT.into(), {
        let mut s = vec!["localhost".to_string(), "127.0.0.1".to_string()];
        s.extend(a.san.iter().cloned());
        if !host.is_empty() && !s.contains(&host) {
            s.push(host);
        }
        s
    })];
    roles.extend([OPERATOR, MONITOR].iter().map(|r| (r.to_string(), Vec::new())));
    roles.extend(a.extra.iter().map(|r| (r.clone(), Vec::new())));
    for (role, sans) in &roles {
        let mut p = params(role, sans.clone(), a.days)?;
        p.key_usages = vec![KeyUsagePurpose::DigitalSignature, KeyUsagePurpose::KeyEncipherment];
        p.extended_key_usages = vec![ExtendedKeyUsagePurpose::ServerAuth, ExtendedKeyUsagePurpose::ClientAuth];
        let key = KeyPair::generate()?;
        let cert = p.signed_by(&key, &issuer)?;
        write(&dir.join(format!("{role}.pem")), &cert.pem(), false, a.force)?;
        write(&dir.join(format!("{role}-key.pem")), &key.serialize_pem(), true, a.force)?;
        let robot = (role == ROBOT).then_some(a.robot_id.as_str());
        let config = zenoh_config(&dir, role, &a.endpoint, robot);
        write(&dir.join(format!("{role}.json5")), &serde_json::to_string_pretty(&config)?, false, a.force)?;
    }
    println!(
        "merlin certs: {} signed by {}; Zenoh configurations {}",
        roles.iter().map(|(r, _)| format!("{r}.pem")).collect::<Vec<_>>().join(", "),
        dir.join("ca.pem").display(),
        roles.iter().map(|(r, _)| format!("{r}.json5")).collect::<Vec<_>>().join(", ")
    );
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
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
