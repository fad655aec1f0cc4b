//! The learned cascade across the libtorch plugin's ABI ([`crate::torch`]): `svm-insert`'s
//! [`ScaleNet`] is a handle to a network loaded in the plugin, with the methods inference and
//! `train-scale` use; the plugin's side is [`serve`].
//!
//! | op | request | reply |
//! |---|---|---|
//! | `scalenet.embedded` | `null` | [`NetReply`] (the shipped weights) |
//! | `scalenet.load` | `{"path"}` | [`NetReply`] |
//! | `scalenet.train` | [`TrainOptions`] (progress lines through the callback) | [`NetReply`] with the report |
//! | `scalenet.predict` | [`PredictRequest`] | `[h_cam, sigma, [h_obj…]]` |
//! | `scalenet.to_bytes` | `{"handle", "provenance"}` | the safetensors bytes (not JSON) |
//! | `scalenet.drop` | `{"handle"}` | `null` |
//!
//! # Conventions
//! As in [`super`].

use std::collections::BTreeMap;

use serde::{Deserialize, Serialize};

#[cfg(svm_torch)]
use super::TrainOptions;
use super::{SceneInput, TrainReport};

/// A network loaded in the plugin.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct NetReply {
    pub handle: u64,
    /// Header fields of the file it was loaded from (training provenance).
    pub provenance: BTreeMap<String, String>,
    /// The training report (`scalenet.train`).
    pub report: Option<TrainReport>,
}

/// One scene for the first `layers` layers of a network.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct PredictRequest {
    pub handle: u64,
    pub input: SceneInput,
    pub layers: usize,
}

#[derive(Debug, Clone, Serialize, Deserialize)]
struct HandleRequest {
    handle: u64,
    #[serde(default)]
    provenance: BTreeMap<String, String>,
}

#[derive(Debug, Clone, Serialize, Deserialize)]
struct LoadRequest {
    path: std::path::PathBuf,
}

#[cfg(not(svm_torch))]
pub use client::{train, with_embedded, ScaleNet};

#[cfg(not(svm_torch))]
mod client {
    use std::collections::BTreeMap;
    use std::path::Path;
    use std::sync::OnceLock;

    use super::super::{
        check_options, LearnedError, Result, SceneInput, TrainOptions, TrainReport,
    };
    use super::{HandleRequest, LoadRequest, NetReply, PredictRequest};
    use crate::torch;

    /// The network and its weights (a handle to them in the libtorch plugin).
    #[derive(Debug)]
    pub struct ScaleNet {
        handle: u64,
        /// Header fields of the file it was loaded from (training provenance), if any.
        pub provenance: BTreeMap<String, String>,
    }

    impl ScaleNet {
        fn of(r: NetReply) -> ScaleNet {
            ScaleNet {
                handle: r.handle,
                provenance: r.provenance,
            }
        }

        /// The shipped weights.
        pub fn embedded() -> Result<ScaleNet> {
            let r: NetReply = torch::call_json("scalenet.embedded", &(), &[], None)?;
            Ok(Self::of(r))
        }

        /// Read weights from a safetensors file.
        pub fn load(path: &Path) -> Result<ScaleNet> {
            let req = LoadRequest {
                path: path.to_owned(),
            };
            Ok(Self::of(torch::call_json(
                "scalenet.load",
                &req,
                &[],
                None,
            )?))
        }

        /// See the plugin side's `ScaleNet::predict`: camera height, its σ, object heights.
        pub fn predict(&self, input: &SceneInput, layers: usize) -> Result<(f64, f64, Vec<f64>)> {
            let req = PredictRequest {
                handle: self.handle,
                input: input.clone(),
                layers,
            };
            Ok(torch::call_json("scalenet.predict", &req, &[], None)?)
        }

        /// Serialise the weights with the header and `provenance` (extra header fields).
        pub fn to_bytes(&self, provenance: &BTreeMap<String, String>) -> Result<Vec<u8>> {
            let req = HandleRequest {
                handle: self.handle,
                provenance: provenance.clone(),
            };
            let op = "scalenet.to_bytes";
            Ok(torch::call(op, &torch::to_request(op, &req)?, &[], None)?)
        }

        /// Write the weights to `path` (safetensors).
        pub fn save(&self, path: &Path, provenance: &BTreeMap<String, String>) -> Result<()> {
            let bytes = self.to_bytes(provenance)?;
            std::fs::write(path, bytes).map_err(|source| LearnedError::Io {
                path: path.display().to_string(),
                source,
            })
        }
    }

    impl Drop for ScaleNet {
        fn drop(&mut self) {
            // The weights stay in the plugin if this fails; nothing else can be done here.
            let req = HandleRequest {
                handle: self.handle,
                provenance: BTreeMap::new(),
            };
            let _ = torch::call_json::<_, serde_json::Value>("scalenet.drop", &req, &[], None);
        }
    }

    /// Run `f` with the embedded network (loaded on first use in this process).
    pub fn with_embedded<R>(f: impl FnOnce(&ScaleNet) -> R) -> Result<R> {
        static EMBEDDED: OnceLock<ScaleNet> = OnceLock::new();
        let net = match EMBEDDED.get() {
            Some(n) => n,
            None => {
                let n = ScaleNet::embedded()?;
                EMBEDDED.get_or_init(|| n)
            }
        };
        Ok(f(net))
    }

    /// Train a cascade from scratch (in the plugin). `log` receives progress lines.
    pub fn train(
        opts: &TrainOptions,
        mut log: impl FnMut(&str),
    ) -> Result<(ScaleNet, TrainReport)> {
        check_options(opts)?;
        let r: NetReply = torch::call_json("scalenet.train", opts, &[], Some(&mut log))?;
        let report = r.report.clone().ok_or_else(|| {
            LearnedError::Plugin(torch::TorchError::Failed(
                "scalenet.train: no training report".into(),
            ))
        })?;
        Ok((ScaleNet::of(r), report))
    }
}

/// The plugin's side: runs a `scalenet.*` operation (`None` for other operations).
#[cfg(svm_torch)]
pub fn serve(
    op: &str,
    request: &[u8],
    log: &mut dyn FnMut(&str),
) -> Option<Result<Vec<u8>, String>> {
    use std::collections::HashMap;
    use std::sync::atomic::{AtomicU64, Ordering};
    use std::sync::{Mutex, OnceLock};

    use super::ScaleNet;

    static NETS: OnceLock<Mutex<HashMap<u64, ScaleNet>>> = OnceLock::new();
    static NEXT: AtomicU64 = AtomicU64::new(1);
    let table = NETS.get_or_init(Default::default);
    let lock = || {
        table
            .lock()
            .map_err(|_| format!("{op}: a network call panicked"))
    };
    let parse = |e: serde_json::Error| format!("{op}: bad request: {e}");
    let reply = |v: serde_json::Result<Vec<u8>>| v.map_err(|e| format!("{op}: {e}"));
    let keep = |net: ScaleNet, report: Option<TrainReport>| -> Result<Vec<u8>, String> {
        let handle = NEXT.fetch_add(1, Ordering::Relaxed);
        let provenance = net.provenance.clone();
        lock()?.insert(handle, net);
        reply(serde_json::to_vec(&NetReply {
            handle,
            provenance,
            report,
        }))
    };
    let mut run = || -> Result<Vec<u8>, String> {
        let e = |e: super::LearnedError| e.to_string();
        match op {
            "scalenet.embedded" => keep(ScaleNet::embedded().map_err(e)?, None),
            "scalenet.load" => {
                let r: LoadRequest = serde_json::from_slice(request).map_err(parse)?;
                keep(ScaleNet::load(&r.path).map_err(e)?, None)
            }
            "scalenet.train" => {
                let o: TrainOptions = serde_json::from_slice(request).map_err(parse)?;
                let (net, report) = super::train(&o, &mut *log).map_err(e)?;
                keep(net, Some(report))
            }
            "scalenet.predict" => {
                let r: PredictRequest = serde_json::from_slice(request).map_err(parse)?;
                let nets = lock()?;
                let net = nets
                    .get(&r.handle)
                    .ok_or_else(|| format!("{op}: no network {}", r.handle))?;
                reply(serde_json::to_vec(
                    &net.predict(&r.input, r.layers).map_err(e)?,
                ))
            }
            "scalenet.to_bytes" => {
                let r: HandleRequest = serde_json::from_slice(request).map_err(parse)?;
                let nets = lock()?;
                let net = nets
                    .get(&r.handle)
                    .ok_or_else(|| format!("{op}: no network {}", r.handle))?;
                net.to_bytes(&r.provenance).map_err(e)
            }
            "scalenet.drop" => {
                let r: HandleRequest = serde_json::from_slice(request).map_err(parse)?;
                lock()?.remove(&r.handle);
                Ok(b"null".to_vec())
            }
            _ => Err(format!("unknown operation {op}")),
        }
    };
    op.starts_with("scalenet.").then(&mut run)
}
