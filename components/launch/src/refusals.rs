//! The router's log of refusals: Zenoh reports a TLS handshake it turned away at debug level and
//! an access-control denial at trace level, among thousands of lines about everything else. This
//! `tracing` layer listens to those callsites only and writes one line to stderr per kind of
//! refusal (again at its 10th, 100th, ... time, with the count), plus who connected, and Zenoh's
//! own warnings and errors.
//!
//! Zenoh also evaluates every kind of message once when a key expression is declared, to cache
//! the answers, and traces each answer alike; those evaluations follow its "caching permissions"
//! line on the same thread and are not attempts, so they are skipped.

use std::cell::RefCell;
use std::collections::HashMap;
use std::fmt::Write as _;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{Arc, Mutex};

use tracing::field::{Field, Visit};
use tracing::subscriber::Interest;
use tracing::{Event, Level, Metadata, Subscriber};
use tracing_subscriber::layer::{Context, Layer, SubscriberExt};

const TLS: &str = "zenoh_link_tls";
const ACCESS: &str = "zenoh::net::routing::interceptor::access_control";

/// Counts what was refused; shared with the layer.
#[derive(Default)]
pub struct Refusals {
    seen: Mutex<HashMap<String, u64>>,
    total: AtomicU64,
}

impl Refusals {
    /// Refusals so far.
    pub fn total(&self) -> u64 {
        self.total.load(Ordering::Relaxed)
    }

    fn count(&self, line: String, refused: bool) {
        if refused {
            self.total.fetch_add(1, Ordering::Relaxed);
        }
        let Ok(mut seen) = self.seen.lock() else { return };
        let n = seen.entry(line.clone()).or_default();
        *n += 1;
        if *n == 1 {
            eprintln!("merlin router: {line}");
        } else if n.is_power_of_ten() {
            eprintln!("merlin router: {line} ({n} times)");
        }
    }
}

trait PowerOfTen {
    fn is_power_of_ten(&self) -> bool;
}

impl PowerOfTen for u64 {
    fn is_power_of_ten(&self) -> bool {
        let mut n = *self;
        while n >= 10 && n.is_multiple_of(10) {
            n /= 10;
        }
        n == 1
    }
}

/// What the log says of an event: the line and whether it is a refusal; `None`: not worth a line.
fn classify(target: &str, level: Level, message: &str) -> Option<(String, bool)> {
    if target.starts_with(TLS) {
        if let Some(why) = message.strip_prefix("Can not accept TLS connection: ") {
            return Some((format!("refused a TLS connection: {why}"), true));
        }
        if message.starts_with("Accepted TLS connection") {
            return Some((message.to_string(), false));
        }
        // a failed handshake is a warning, with a hint that fits only a full file table
        if level == Level::WARN {
            let why = message.trim_end_matches(" Hint: increase the system open file limit.").trim_end_matches('.');
            return Some((format!("refused a TLS connection: {why}"), true));
        }
    }
    if target.starts_with(ACCESS) {
        let m = message.strip_prefix("Using cached result: ").unwrap_or(message);
        if m.contains(" is unauthorized to ") || m.contains("has an authorization error") {
            return Some((format!("denied: {m}"), true));
        }
        if m.contains("did not match any configured ACL subject") {
            return Some((format!("no role: {m}"), true));
        }
        return None;
    }
    (level <= Level::WARN && target.starts_with("zenoh")).then(|| (format!("{level} {target}: {message}"), false))
}

/// Whether a callsite is one the layer reads.
fn wanted(m: &Metadata<'_>) -> bool {
    let t = m.target();
    t.starts_with(ACCESS) || (t.starts_with(TLS) && *m.level() <= Level::DEBUG) || (t.starts_with("zenoh") && *m.level() <= Level::WARN)
}

thread_local! {
    /// The flow and key expression whose permissions this thread is caching, if it is.
    static CACHING: RefCell<Option<(String, String)>> = const { RefCell::new(None) };
}

/// Whether an access-control event is part of a cache computation, not an attempt; keeps track
/// of the computation this thread is in.
fn caching(message: &str) -> bool {
    if let Some(rest) = message.strip_prefix("ACL (")
        && let Some((flow, rest)) = rest.split_once("): caching permissions for `")
        && let Some((key, _)) = rest.split_once('`')
    {
        CACHING.with(|c| *c.borrow_mut() = Some((format!("({flow})"), format!(" on {key}"))));
        return true;
    }
    CACHING.with(|c| {
        let mut c = c.borrow_mut();
        let part = c.as_ref().is_some_and(|(flow, on)| {
            !message.starts_with("Using cached result") && message.contains(flow.as_str()) && message.ends_with(on.as_str())
        });
        if !part {
            *c = None;
        }
        part
    })
}

struct Message(String);

impl Visit for Message {
    fn record_debug(&mut self, field: &Field, value: &dyn std::fmt::Debug) {
        if field.name() == "message" {
            let _ = write!(self.0, "{value:?}");
        }
    }
}

struct RefusalLayer(Arc<Refusals>);

impl<S: Subscriber> Layer<S> for RefusalLayer {
    fn register_callsite(&self, m: &'static Metadata<'static>) -> Interest {
        if wanted(m) { Interest::always() } else { Interest::never() }
    }

    fn enabled(&self, m: &Metadata<'_>, _: Context<'_, S>) -> bool {
        wanted(m)
    }

    fn on_event(&self, event: &Event<'_>, _: Context<'_, S>) {
        let mut m = Message(String::new());
        event.record(&mut m);
        if event.metadata().target().starts_with(ACCESS) && caching(&m.0) {
            return;
        }
        if let Some((line, refused)) = classify(event.metadata().target(), *event.metadata().level(), &m.0) {
            self.0.count(line, refused);
        }
    }
}

/// Installs the layer as the process's `tracing` subscriber; the counts it keeps.
pub fn install() -> Arc<Refusals> {
    let refusals = Arc::new(Refusals::default());
    let subscriber = tracing_subscriber::registry().with(RefusalLayer(refusals.clone()));
    if tracing::subscriber::set_global_default(subscriber).is_err() {
        eprintln!("merlin router: a tracing subscriber is installed already: refusals are not logged");
    }
    refusals
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn refusals_are_told_from_the_rest() {
        let tls = classify(TLS, Level::DEBUG, "Can not accept TLS connection: invalid peer certificate: UnknownIssuer").unwrap();
        assert_eq!(tls, ("refused a TLS connection: invalid peer certificate: UnknownIssuer".into(), true));
        let expired = classify(
            TLS,
            Level::WARN,
            "invalid peer certificate: certificate expired: verification time 2. Hint: increase the system open file limit.",
        );
        assert_eq!(expired.unwrap().0, "refused a TLS connection: invalid peer certificate: certificate expired: verification time 2");
        let denied =
            classify(ACCESS, Level::TRACE, "Using cached result: 1f on stranger is unauthorized to Put (ingress) on merlin/a/goal");
        assert!(denied.unwrap().0.starts_with("denied: 1f on stranger"));
        assert_eq!(classify(ACCESS, Level::TRACE, "1f on monitor is authorized to Put (egress) on merlin/a/state"), None);
        assert_eq!(classify("zenoh_transport", Level::DEBUG, "anything"), None);
        assert!(!classify("zenoh_transport", Level::WARN, "a warning").unwrap().1);
        assert!(caching("ACL (ingress): caching permissions for `merlin/a/goal` ..."));
        assert!(caching("1f on monitor is unauthorized to Put (ingress) on merlin/a/goal"), "part of the cache");
        assert!(!caching("Using cached result: 1f on monitor is unauthorized to Put (ingress) on merlin/a/goal"), "an attempt");
        assert!(!caching("1f on monitor is unauthorized to Put (ingress) on merlin/a/goal"), "the computation is over");
        assert!([1u64, 10, 100, 1000].iter().all(|n| n.is_power_of_ten()) && ![2u64, 20, 11, 0].iter().any(|n| n.is_power_of_ten()));
    }
}
