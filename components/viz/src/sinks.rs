//! Where the Rerun data goes: a viewer to connect to over gRPC, a gRPC server a viewer connects
//! to later (remote monitoring), an `.rrd` file; any together, under one recording id.

use std::path::PathBuf;
use std::str::FromStr;

use anyhow::{Context, Result, bail};
use re_sdk::sink::LogSink;
use re_sdk::{RecordingStream, RecordingStreamBuilder};

/// The application id of every merlin recording (the viewer groups them by it).
pub const APPLICATION_ID: &str = "merlin";

/// Sink options (shared by `merlin-viz`, `merlin viz`, `merlin run` and `merlin launch`).
#[derive(clap::Args, Debug, Clone, Default)]
pub struct SinkArgs {
    /// Stream to a running viewer, e.g. rerun+http://127.0.0.1:9876/proxy (or HOST:PORT).
    #[arg(long)]
    pub rerun_connect: Option<String>,
    /// Serve the stream over gRPC on this port for viewers that connect later
    /// (`rerun --connect rerun+http://ROBOT:PORT/proxy`).
    #[arg(long)]
    pub rerun_serve: Option<u16>,
    /// Address the gRPC server binds (0.0.0.0: every interface, for a laptop on the network).
    #[arg(long, default_value = "127.0.0.1")]
    pub rerun_bind: String,
    /// Memory the gRPC server keeps for late viewers [MiB]; the oldest data goes first.
    #[arg(long, default_value_t = 256)]
    pub rerun_memory_mib: u64,
    /// Write the stream to this `.rrd` file.
    #[arg(long)]
    pub save_rrd: Option<PathBuf>,
    /// The recording id (every process of one run shares it; default: a new one).
    #[arg(long)]
    pub recording_id: Option<String>,
    /// Draw everything under this entity path (`robots/r1`: robots of a fleet in one viewer).
    #[arg(long, default_value = "")]
    pub entity_root: String,
}

impl SinkArgs {
    /// Whether any sink is asked for.
    pub fn any(&self) -> bool {
        self.rerun_connect.is_some() || self.rerun_serve.is_some() || self.save_rrd.is_some()
    }

    /// These options as command-line arguments (for a child process).
    pub fn to_args(&self) -> Vec<String> {
        let mut a = Vec::new();
        if let Some(c) = &self.rerun_connect {
            a.extend(["--rerun-connect".into(), c.clone()]);
        }
        if let Some(p) = self.rerun_serve {
            a.extend(["--rerun-serve".into(), p.to_string(), "--rerun-bind".into(), self.rerun_bind.clone()]);
            a.extend(["--rerun-memory-mib".into(), self.rerun_memory_mib.to_string()]);
        }
        if let Some(f) = &self.save_rrd {
            a.extend(["--save-rrd".into(), f.display().to_string()]);
        }
        if let Some(id) = &self.recording_id {
            a.extend(["--recording-id".into(), id.clone()]);
        }
        if !self.entity_root.is_empty() {
            a.extend(["--entity-root".into(), self.entity_root.clone()]);
        }
        a
    }
}

/// `ADDR` as a proxy URL: `HOST:PORT` becomes `rerun+http://HOST:PORT/proxy`.
pub fn proxy_url(addr: &str) -> String {
    if addr.contains("://") { addr.to_string() } else { format!("rerun+http://{addr}/proxy") }
}

/// A recording stream to every sink asked for; an error if none is.
pub fn open(a: &SinkArgs) -> Result<RecordingStream> {
    let mut sinks: Vec<Box<dyn LogSink>> = Vec::new();
    if let Some(c) = &a.rerun_connect {
        let url = proxy_url(c);
        let uri =
            re_sdk::external::re_uri::ProxyUri::from_str(&url).with_context(|| format!("--rerun-connect {c:?}: not a Rerun proxy URL"))?;
        sinks.push(Box::new(re_sdk::sink::GrpcSink::new(uri)));
    }
    if let Some(port) = a.rerun_serve {
        let options =
            re_sdk::ServerOptions { memory_limit: re_sdk::MemoryLimit::from_bytes(a.rerun_memory_mib * 1024 * 1024), ..Default::default() };
        let server = re_sdk::grpc_server::GrpcServerSink::new(&a.rerun_bind, port, options)
            .with_context(|| format!("--rerun-bind {:?} --rerun-serve {port}: not an address", a.rerun_bind))?;
        sinks.push(Box::new(server));
    }
    if let Some(f) = &a.save_rrd {
        let sink = re_sdk::sink::FileSink::new(f).with_context(|| format!("--save-rrd {}: cannot write", f.display()))?;
        sinks.push(Box::new(sink));
    }
    if sinks.is_empty() {
        bail!("no Rerun sink: give --rerun-connect ADDR, --rerun-serve PORT or --save-rrd FILE");
    }
    let mut b = RecordingStreamBuilder::new(APPLICATION_ID);
    if let Some(id) = &a.recording_id {
        b = b.recording_id(id.clone());
    }
    Ok(b.set_sinks(sinks)?)
}
