//! Convert a TFJS graph model (a plain convolutional graph: no control flow) to TorchScript by
//! running its graph with `tch` ops and tracing that run; check the result against TensorFlow.js.
//! Used once for the person-segmentation model (`tools/convert_segmentation.sh`, which runs it);
//! its outputs are committed.
//!
//! ```text
//! # 1. network inputs from photos: each photo stretched to the model's input, RGB / 255, NHWC f32
//! #    (DIR/NAME.in.f32, and DIR/NAME.png: the same input as 8-bit RGB)
//! cargo run --release --example tfjs_to_torchscript -- inputs MODEL.json DIR PHOTO...
//! # 2. TensorFlow.js's outputs on them (DIR/NAME.out.f32)
//! node tools/tfjs_reference.mjs MODEL.json DIR
//! # 3. convert, save, reload and compare with TensorFlow.js (one JSON line appended to REPORT)
//! cargo run --release --example tfjs_to_torchscript -- convert MODEL.json OUT.pt DIR REPORT
//! ```
//!
//! The traced module takes NCHW f32 `[N, C, H, W]` (any N; the graph's layout is NHWC, so the
//! interpreter works in NCHW and turns the constants) and returns the first output of the model's
//! signature in NCHW. Ops: Conv2D, DepthwiseConv2dNative, Conv2DBackpropInput (TF's `SAME` /
//! `VALID` padding, asymmetric where TF pads asymmetrically), AvgPool (`VALID`), ResizeBilinear
//! (half-pixel centres, no corner alignment), Add, AddV2, AddN, Mul, Relu, Relu6, Sigmoid.
//! Weights: float32, or fp16-quantised float32 (TFJS's `quantization.dtype = float16`); int32.
//! Anything else stops the conversion with the op's name.

use std::collections::HashMap;
use std::path::{Path, PathBuf};

use serde_json::Value;
use tch::{CModule, Device, Kind, Tensor};

type Res<T> = Result<T, String>;

fn main() {
    if let Err(e) = run() {
        eprintln!("tfjs_to_torchscript: {e}");
        std::process::exit(1);
    }
}

fn run() -> Res<()> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    match args.first().map(String::as_str) {
        Some("inputs") if args.len() >= 4 => {
            let g = Graph::load(Path::new(&args[1]))?;
            write_inputs(&g, Path::new(&args[2]), &args[3..])
        }
        Some("convert") if args.len() == 5 => {
            let g = Graph::load(Path::new(&args[1]))?;
            convert(
                &g,
                Path::new(&args[2]),
                Path::new(&args[3]),
                Path::new(&args[4]),
            )
        }
        _ => Err(
            "usage: tfjs_to_torchscript inputs MODEL.json DIR PHOTO... | \
                  convert MODEL.json OUT.pt DIR REPORT.jsonl"
                .into(),
        ),
    }
}

/// One node of the graph.
struct Node {
    name: String,
    op: String,
    inputs: Vec<String>,
    attr: Value,
}

struct Graph {
    nodes: Vec<Node>,
    consts: HashMap<String, Tensor>,
    input: String,
    /// NHWC input shape.
    input_shape: Vec<i64>,
    output: String,
}

fn half_to_f32(h: u16) -> f32 {
    let sign = if h & 0x8000 != 0 { -1.0 } else { 1.0 };
    let exp = i32::from((h >> 10) & 0x1f);
    let man = f32::from(h & 0x3ff);
    match exp {
        0 => sign * man * 2f32.powi(-24),
        31 => f32::NAN,
        _ => sign * (1.0 + man / 1024.0) * 2f32.powi(exp - 15),
    }
}

fn json_i64s(v: &Value) -> Vec<i64> {
    v.as_array()
        .map(|a| {
            a.iter()
                .filter_map(|x| {
                    x.as_i64()
                        .or_else(|| x.as_str().and_then(|s| s.parse().ok()))
                })
                .collect()
        })
        .unwrap_or_default()
}

impl Graph {
    fn load(path: &Path) -> Res<Self> {
        let text = std::fs::read_to_string(path).map_err(|e| format!("{}: {e}", path.display()))?;
        let j: Value =
            serde_json::from_str(&text).map_err(|e| format!("{}: {e}", path.display()))?;
        let dir = path.parent().unwrap_or(Path::new("."));
        let mut consts = HashMap::new();
        for group in j["weightsManifest"]
            .as_array()
            .ok_or("no weightsManifest")?
        {
            let mut bytes = Vec::new();
            for p in group["paths"].as_array().ok_or("no paths")? {
                let f = dir.join(p.as_str().ok_or("bad path")?);
                bytes.extend(std::fs::read(&f).map_err(|e| format!("{}: {e}", f.display()))?);
            }
            let mut off = 0usize;
            for w in group["weights"].as_array().ok_or("no weights")? {
                let name = w["name"]
                    .as_str()
                    .ok_or("weight without a name")?
                    .to_string();
                let shape = json_i64s(&w["shape"]);
                let n: usize = shape.iter().product::<i64>().max(1) as usize;
                let quant = w["quantization"]["dtype"].as_str();
                let t = match (w["dtype"].as_str(), quant) {
                    (Some("float32"), Some("float16")) => {
                        let v: Vec<f32> = bytes[off..off + 2 * n]
                            .chunks_exact(2)
                            .map(|c| half_to_f32(u16::from_le_bytes([c[0], c[1]])))
                            .collect();
                        off += 2 * n;
                        Tensor::from_slice(&v)
                    }
                    (Some("float32"), None) => {
                        let v: Vec<f32> = bytes[off..off + 4 * n]
                            .chunks_exact(4)
                            .map(|c| f32::from_le_bytes([c[0], c[1], c[2], c[3]]))
                            .collect();
                        off += 4 * n;
                        Tensor::from_slice(&v)
                    }
                    (Some("int32"), None) => {
                        let v: Vec<i32> = bytes[off..off + 4 * n]
                            .chunks_exact(4)
                            .map(|c| i32::from_le_bytes([c[0], c[1], c[2], c[3]]))
                            .collect();
                        off += 4 * n;
                        Tensor::from_slice(&v)
                    }
                    (d, q) => return Err(format!("weight {name}: dtype {d:?} quantised {q:?}")),
                };
                let t = if shape.is_empty() {
                    t.reshape([] as [i64; 0])
                } else {
                    t.reshape(&shape)
                };
                consts.insert(name, t);
            }
        }
        let mut nodes = Vec::new();
        let mut input = None;
        let mut input_shape = Vec::new();
        for n in j["modelTopology"]["node"].as_array().ok_or("no nodes")? {
            let op = n["op"].as_str().unwrap_or_default().to_string();
            let name = n["name"].as_str().unwrap_or_default().to_string();
            if op == "Const" {
                continue;
            }
            if op == "Placeholder" {
                input_shape = n["attr"]["shape"]["shape"]["dim"]
                    .as_array()
                    .map(|d| {
                        d.iter()
                            .map(|x| json_i64s(&Value::Array(vec![x["size"].clone()]))[0])
                            .collect()
                    })
                    .unwrap_or_default();
                input = Some(name);
                continue;
            }
            let inputs = n["input"]
                .as_array()
                .map(|a| {
                    a.iter()
                        .filter_map(|x| x.as_str())
                        .map(str::to_string)
                        .collect()
                })
                .unwrap_or_default();
            nodes.push(Node {
                name,
                op,
                inputs,
                attr: n["attr"].clone(),
            });
        }
        let output = j["signature"]["outputs"]
            .as_object()
            .and_then(|o| o.keys().next())
            .map(|k| k.trim_end_matches(":0").to_string())
            .ok_or("no output in the signature")?;
        Ok(Self {
            nodes,
            consts,
            input: input.ok_or("no Placeholder")?,
            input_shape,
            output,
        })
    }

    /// Run the graph on an NCHW input with tch ops; returns the output in NCHW.
    fn forward(&self, x: &Tensor) -> Res<Tensor> {
        let mut vals: HashMap<&str, Tensor> = HashMap::new();
        vals.insert(self.input.as_str(), x.shallow_clone());
        for n in &self.nodes {
            let arg = |i: usize| -> Res<Tensor> {
                let name = n
                    .inputs
                    .get(i)
                    .ok_or_else(|| format!("{}: missing input {i}", n.name))?;
                let name = name.trim_end_matches(":0");
                if let Some(v) = vals.get(name) {
                    return Ok(v.shallow_clone());
                }
                let c = self
                    .consts
                    .get(name)
                    .ok_or_else(|| format!("{}: unknown input {name}", n.name))?;
                Ok(nhwc_const_to_nchw(c))
            };
            let raw = |i: usize| -> Res<&Tensor> {
                let name = n.inputs[i].trim_end_matches(":0");
                self.consts
                    .get(name)
                    .ok_or_else(|| format!("{}: {name} is not a constant", n.name))
            };
            let y = match n.op.as_str() {
                "Add" | "AddV2" => arg(0)? + arg(1)?,
                "Mul" => arg(0)? * arg(1)?,
                "AddN" => {
                    let mut s = arg(0)?;
                    for i in 1..n.inputs.len() {
                        s += arg(i)?;
                    }
                    s
                }
                "Relu" => arg(0)?.relu(),
                "Relu6" => arg(0)?.clamp(0.0, 6.0),
                "Sigmoid" => arg(0)?.sigmoid(),
                "Conv2D" | "DepthwiseConv2dNative" => {
                    let depthwise = n.op == "DepthwiseConv2dNative";
                    let w = raw(1)?;
                    let (kh, kw) = (w.size()[0], w.size()[1]);
                    let w = if depthwise {
                        let (cin, mult) = (w.size()[2], w.size()[3]);
                        w.permute([2, 3, 0, 1]).reshape([cin * mult, 1, kh, kw])
                    } else {
                        w.permute([3, 2, 0, 1])
                    };
                    let s = strides(n)?;
                    let d = json_i64s(&n.attr["dilations"]["list"]["i"]);
                    if d.iter().any(|&v| v != 1) {
                        return Err(format!("{}: dilations {d:?}", n.name));
                    }
                    let x = arg(0)?;
                    let (h, wd) = (x.size()[2], x.size()[3]);
                    let x = match padding(n)?.as_str() {
                        "SAME" => {
                            let (t, b) = same_pad(h, kh, s);
                            let (l, r) = same_pad(wd, kw, s);
                            x.constant_pad_nd([l, r, t, b])
                        }
                        _ => x,
                    };
                    let groups = if depthwise { x.size()[1] } else { 1 };
                    x.conv2d(
                        &w.contiguous(),
                        None::<Tensor>,
                        [s, s],
                        [0, 0],
                        [1, 1],
                        groups,
                    )
                }
                "Conv2DBackpropInput" => {
                    let sizes = Vec::<i32>::try_from(raw(0)?).map_err(|e| e.to_string())?;
                    let w = raw(1)?;
                    let (kh, kw) = (w.size()[0], w.size()[1]);
                    let w = w.permute([3, 2, 0, 1]).contiguous();
                    let s = strides(n)?;
                    let x = arg(2)?;
                    let full =
                        x.conv_transpose2d(&w, None::<Tensor>, [s, s], [0, 0], [0, 0], 1, [1, 1]);
                    let (oh, ow) = (i64::from(sizes[1]), i64::from(sizes[2]));
                    let (t, l) = match padding(n)?.as_str() {
                        "SAME" => (same_pad(oh, kh, s).0, same_pad(ow, kw, s).0),
                        _ => (0, 0),
                    };
                    full.narrow(2, t, oh).narrow(3, l, ow)
                }
                "AvgPool" => {
                    if padding(n)? != "VALID" {
                        return Err(format!("{}: AvgPool padding must be VALID", n.name));
                    }
                    let k = json_i64s(&n.attr["ksize"]["list"]["i"]);
                    let s = strides(n)?;
                    arg(0)?.avg_pool2d([k[1], k[2]], [s, s], [0, 0], false, true, None::<i64>)
                }
                "ResizeBilinear" => {
                    if n.attr["align_corners"]["b"].as_bool() == Some(true)
                        || n.attr["half_pixel_centers"]["b"].as_bool() != Some(true)
                    {
                        return Err(format!("{}: only half-pixel-centre resizing", n.name));
                    }
                    let size = Vec::<i32>::try_from(raw(1)?).map_err(|e| e.to_string())?;
                    arg(0)?.upsample_bilinear2d(
                        [i64::from(size[0]), i64::from(size[1])],
                        false,
                        None::<f64>,
                        None::<f64>,
                    )
                }
                op => return Err(format!("{}: op {op} is not supported", n.name)),
            };
            vals.insert(n.name.as_str(), y);
        }
        vals.remove(self.output.as_str())
            .ok_or_else(|| format!("output {} not computed", self.output))
    }
}

/// TF's `SAME` padding of one axis: (before, after).
fn same_pad(n: i64, k: i64, s: i64) -> (i64, i64) {
    let out = (n + s - 1) / s;
    let total = ((out - 1) * s + k - n).max(0);
    (total / 2, total - total / 2)
}

fn strides(n: &Node) -> Res<i64> {
    let s = json_i64s(&n.attr["strides"]["list"]["i"]);
    if s.len() != 4 || s[1] != s[2] {
        return Err(format!("{}: strides {s:?}", n.name));
    }
    Ok(s[1])
}

fn padding(n: &Node) -> Res<String> {
    use std::io::Read;
    // TFJS stores string attributes base64-encoded.
    let b64 = n.attr["padding"]["s"]
        .as_str()
        .ok_or_else(|| format!("{}: no padding", n.name))?;
    let table = b"ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz0123456789+/";
    let mut bits = 0u32;
    let mut nbits = 0;
    let mut out = Vec::new();
    for c in b64.bytes().take_while(|&c| c != b'=') {
        let v = table.iter().position(|&t| t == c).ok_or("bad base64")? as u32;
        bits = (bits << 6) | v;
        nbits += 6;
        if nbits >= 8 {
            nbits -= 8;
            out.push((bits >> nbits) as u8);
        }
    }
    let mut s = String::new();
    out.as_slice()
        .read_to_string(&mut s)
        .map_err(|e| e.to_string())?;
    Ok(s)
}

/// A constant broadcast against NHWC activations, turned to broadcast against NCHW ones.
fn nhwc_const_to_nchw(c: &Tensor) -> Tensor {
    let dims = c.size();
    if dims.is_empty() || dims.len() > 4 {
        return c.shallow_clone();
    }
    let mut shape = vec![1i64; 4 - dims.len()];
    shape.extend(&dims);
    c.reshape(&shape).permute([0, 3, 1, 2]).contiguous()
}

fn read_f32(path: &Path) -> Res<Vec<f32>> {
    let b = std::fs::read(path).map_err(|e| format!("{}: {e}", path.display()))?;
    Ok(b.chunks_exact(4)
        .map(|c| f32::from_le_bytes([c[0], c[1], c[2], c[3]]))
        .collect())
}

fn write_inputs(g: &Graph, dir: &Path, photos: &[String]) -> Res<()> {
    std::fs::create_dir_all(dir).map_err(|e| e.to_string())?;
    let (h, w) = (g.input_shape[1] as u32, g.input_shape[2] as u32);
    for p in photos {
        let img = image::open(p).map_err(|e| format!("{p}: {e}"))?.to_rgb8();
        let small = image::imageops::resize(&img, w, h, image::imageops::FilterType::Triangle);
        let bytes: Vec<u8> = small
            .as_raw()
            .iter()
            .flat_map(|&v| (f32::from(v) / 255.0).to_le_bytes())
            .collect();
        let stem = Path::new(p)
            .file_stem()
            .map(|s| s.to_string_lossy().into_owned())
            .unwrap_or_default();
        let f = dir.join(format!("{stem}.in.f32"));
        std::fs::write(&f, bytes).map_err(|e| e.to_string())?;
        // The same input as 8-bit RGB (exact: the f32 input is these bytes / 255).
        let png = dir.join(format!("{stem}.png"));
        small
            .save(&png)
            .map_err(|e| format!("{}: {e}", png.display()))?;
        println!("wrote {} and {}", f.display(), png.display());
    }
    Ok(())
}

fn convert(g: &Graph, out: &Path, dir: &Path, report: &Path) -> Res<()> {
    let _guard = tch::no_grad_guard();
    let shape = &g.input_shape;
    let example = Tensor::rand(
        [1, shape[3], shape[1], shape[2]],
        (Kind::Float, Device::Cpu),
    );
    let mut err = None;
    let traced = CModule::create_by_tracing("TfjsGraph", "forward", &[example], &mut |xs| match g
        .forward(&xs[0])
    {
        Ok(y) => vec![y],
        Err(e) => {
            err = Some(e);
            vec![xs[0].shallow_clone()]
        }
    })
    .map_err(|e| e.to_string())?;
    if let Some(e) = err {
        return Err(e);
    }
    traced
        .save(out)
        .map_err(|e| format!("{}: {e}", out.display()))?;
    let reloaded = CModule::load(out).map_err(|e| e.to_string())?;
    let mut diffs = serde_json::Map::new();
    let mut names: Vec<PathBuf> = std::fs::read_dir(dir)
        .map_err(|e| e.to_string())?
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.to_string_lossy().ends_with(".in.f32"))
        .collect();
    names.sort();
    let mut batch = Vec::new();
    for p in &names {
        let x = Tensor::from_slice(&read_f32(p)?)
            .reshape([1, shape[1], shape[2], shape[3]])
            .permute([0, 3, 1, 2]);
        let reference = read_f32(&PathBuf::from(
            p.to_string_lossy().replace(".in.f32", ".out.f32"),
        ))?;
        let y = reloaded.forward_ts(&[&x]).map_err(|e| e.to_string())?;
        let direct = g.forward(&x)?;
        let flat = |t: &Tensor| -> Res<Vec<f32>> {
            Vec::<f32>::try_from(t.permute([0, 2, 3, 1]).contiguous().flatten(0, -1))
                .map_err(|e| e.to_string())
        };
        let (ys, ds) = (flat(&y)?, flat(&direct)?);
        if ys.len() != reference.len() {
            return Err(format!(
                "{}: {} outputs, TensorFlow.js gave {}",
                p.display(),
                ys.len(),
                reference.len()
            ));
        }
        let maxdiff = |a: &[f32]| {
            a.iter()
                .zip(&reference)
                .map(|(a, b)| (a - b).abs())
                .fold(0f32, f32::max)
        };
        let max_abs = reference.iter().fold(0f32, |m, v| m.max(v.abs()));
        let stem = p
            .file_name()
            .map(|s| s.to_string_lossy().replace(".in.f32", ""))
            .unwrap_or_default();
        println!("{stem}: max |TorchScript − TensorFlow.js| = {:.2e} (interpreter {:.2e}), outputs up to {max_abs:.3}", maxdiff(&ys), maxdiff(&ds));
        diffs.insert(
            stem,
            serde_json::json!({"torchscript": maxdiff(&ys), "interpreter": maxdiff(&ds), "max_abs_output": max_abs}),
        );
        batch.push((x, ys));
    }
    // The traced graph is batch-agnostic: all inputs at once give the same outputs.
    if batch.len() > 1 {
        let xs = Tensor::cat(
            &batch
                .iter()
                .map(|(x, _)| x.shallow_clone())
                .collect::<Vec<_>>(),
            0,
        );
        let y = reloaded.forward_ts(&[&xs]).map_err(|e| e.to_string())?;
        let mut worst = 0f32;
        for (i, (_, single)) in batch.iter().enumerate() {
            let yi = Vec::<f32>::try_from(
                y.get(i as i64)
                    .permute([1, 2, 0])
                    .contiguous()
                    .flatten(0, -1),
            )
            .map_err(|e| e.to_string())?;
            worst = yi
                .iter()
                .zip(single)
                .map(|(a, b)| (a - b).abs())
                .fold(worst, f32::max);
        }
        println!(
            "batch of {}: max |batched − single| = {worst:.2e}",
            batch.len()
        );
        diffs.insert("batched_vs_single".into(), serde_json::json!(worst));
    }
    let line = serde_json::json!({
        "model": out.file_stem().map(|s| s.to_string_lossy().into_owned()),
        "output": g.output.clone(),
        "file": out.file_name().map(|s| s.to_string_lossy().into_owned()),
        "reference": "TensorFlow.js 4.22.0 (cpu backend)",
        "diffs": diffs,
    });
    use std::io::Write;
    let mut f = std::fs::OpenOptions::new()
        .create(true)
        .append(true)
        .open(report)
        .map_err(|e| format!("{}: {e}", report.display()))?;
    writeln!(f, "{line}").map_err(|e| e.to_string())?;
    Ok(())
}
