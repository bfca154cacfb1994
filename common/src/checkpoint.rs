//! Checkpoints: safetensors files of named tensors plus JSON metadata, written atomically.
//!
//! One tensor per parameter tensor of the policy (`params.<name>`), plus the normaliser
//! statistics, the reward-scaling state, Adam's moments and the random streams. The metadata
//! holds env, policy, k, head, step, iteration, the ganglion version, the run's config and an
//! FNV-1a checksum of every tensor's bytes, so a flipped bit is caught. PyTorch's `safetensors`
//! reads these files.

use crate::nn::{Adam, ParamLayout};
use crate::norm::RunningStats;
use safetensors::{Dtype, SafeTensors, tensor::TensorView};
use std::collections::{BTreeMap, HashMap};
use std::path::{Path, PathBuf};

/// A checkpoint that could not be written or read.
#[derive(Debug, thiserror::Error)]
pub enum CheckpointError {
    #[error("{path}: {err}")]
    Io { path: PathBuf, err: std::io::Error },
    #[error("{path}: not a valid safetensors file ({message})")]
    Format { path: PathBuf, message: String },
    #[error("{path}: checksum mismatch: the tensor data is corrupt")]
    Checksum { path: PathBuf },
    #[error("{path}: metadata '{key}' is missing or invalid")]
    Meta { path: PathBuf, key: String },
    #[error("{path}: tensor '{name}' missing")]
    MissingTensor { path: PathBuf, name: String },
    #[error("{path}: tensor '{name}' {detail}")]
    Shape {
        path: PathBuf,
        name: String,
        detail: String,
    },
    #[error("{path}: tensor '{name}' is not part of this policy")]
    ExtraTensor { path: PathBuf, name: String },
}

/// What a checkpoint says about the run that wrote it.
#[derive(Clone, Debug, PartialEq)]
pub struct Meta {
    pub env: String,
    pub policy: String,
    pub k: usize,
    pub head: String,
    pub step: u64,
    pub iteration: u64,
    pub version: String,
    /// The run's resolved config, as TOML.
    pub config: String,
}

/// Everything a learner needs to continue or evaluate.
#[derive(Clone, Debug, PartialEq)]
pub struct Checkpoint {
    pub meta: Meta,
    pub params: Vec<f32>,
    pub obs_stats: RunningStats,
    pub ret_stats: RunningStats,
    /// Running discounted return per global env (reward scaling).
    pub ret_acc: Vec<f64>,
    pub adam: Adam,
    /// Named u64 state: random streams (`rng.*`), env cursors (`envs.*`) and the adaptive
    /// schedule's lr in force (`lr.adaptive`, an f64's bits).
    pub u64s: BTreeMap<String, Vec<u64>>,
    /// Named f32 state: the env cursors' actions (`envs.*`).
    pub f32s: BTreeMap<String, Vec<f32>>,
}

fn fnv1a(h: &mut u64, bytes: &[u8]) {
    for b in bytes {
        *h = (*h ^ *b as u64).wrapping_mul(0x0000_0100_0000_01B3);
    }
}

fn bytes_f32(xs: &[f32]) -> Vec<u8> {
    xs.iter().flat_map(|x| x.to_le_bytes()).collect()
}

fn bytes_f64(xs: &[f64]) -> Vec<u8> {
    xs.iter().flat_map(|x| x.to_le_bytes()).collect()
}

fn bytes_u64(xs: &[u64]) -> Vec<u8> {
    xs.iter().flat_map(|x| x.to_le_bytes()).collect()
}

/// (name, dtype, shape, bytes) of every tensor, sorted by name.
fn tensors(ck: &Checkpoint, layout: &ParamLayout) -> Vec<(String, Dtype, Vec<usize>, Vec<u8>)> {
    let mut t = Vec::new();
    for e in layout.entries() {
        let data = bytes_f32(&ck.params[e.offset..e.offset + e.len()]);
        t.push((
            format!("params.{}", e.name),
            Dtype::F32,
            e.shape.clone(),
            data,
        ));
    }
    for (name, s) in [("obs_norm", &ck.obs_stats), ("ret_norm", &ck.ret_stats)] {
        t.push((
            format!("{name}.mean"),
            Dtype::F64,
            vec![s.dim()],
            bytes_f64(&s.mean),
        ));
        t.push((
            format!("{name}.var"),
            Dtype::F64,
            vec![s.dim()],
            bytes_f64(&s.var),
        ));
        t.push((
            format!("{name}.count"),
            Dtype::F64,
            vec![1],
            bytes_f64(&[s.count]),
        ));
    }
    t.push((
        "ret_acc".into(),
        Dtype::F64,
        vec![ck.ret_acc.len()],
        bytes_f64(&ck.ret_acc),
    ));
    t.push((
        "adam.m".into(),
        Dtype::F32,
        vec![ck.adam.m.len()],
        bytes_f32(&ck.adam.m),
    ));
    t.push((
        "adam.v".into(),
        Dtype::F32,
        vec![ck.adam.v.len()],
        bytes_f32(&ck.adam.v),
    ));
    t.push((
        "adam.t".into(),
        Dtype::U64,
        vec![1],
        bytes_u64(&[ck.adam.t]),
    ));
    t.push((
        "adam.eps".into(),
        Dtype::F32,
        vec![1],
        bytes_f32(&[ck.adam.eps]),
    ));
    for (name, v) in &ck.u64s {
        t.push((name.clone(), Dtype::U64, vec![v.len()], bytes_u64(v)));
    }
    for (name, v) in &ck.f32s {
        t.push((name.clone(), Dtype::F32, vec![v.len()], bytes_f32(v)));
    }
    t.sort_by(|a, b| a.0.cmp(&b.0));
    t
}

fn checksum(t: &[(String, Dtype, Vec<usize>, Vec<u8>)]) -> u64 {
    let mut h = 0xCBF2_9CE4_8422_2325;
    for (name, _, _, data) in t {
        fnv1a(&mut h, name.as_bytes());
        fnv1a(&mut h, data);
    }
    h
}

/// Writes `ck` to `path` through a temporary file and a rename, so a crash never leaves a
/// half-written checkpoint under the final name.
pub fn save(path: &Path, ck: &Checkpoint, layout: &ParamLayout) -> Result<(), CheckpointError> {
    let io = |err| CheckpointError::Io {
        path: path.to_path_buf(),
        err,
    };
    let t = tensors(ck, layout);
    let m = &ck.meta;
    let info: HashMap<String, String> = [
        ("env", m.env.clone()),
        ("policy", m.policy.clone()),
        ("k", m.k.to_string()),
        ("head", m.head.clone()),
        ("step", m.step.to_string()),
        ("iteration", m.iteration.to_string()),
        ("ganglion_version", m.version.clone()),
        ("config", m.config.clone()),
        ("checksum", format!("{:016x}", checksum(&t))),
    ]
    .into_iter()
    .map(|(k, v)| (k.to_string(), v))
    .collect();
    let views: Vec<(String, TensorView)> = t
        .iter()
        .map(|(n, d, s, b)| {
            (
                n.clone(),
                TensorView::new(*d, s.clone(), b).expect("sizes match"),
            )
        })
        .collect();
    let bytes = safetensors::serialize(views, Some(info)).map_err(|e| CheckpointError::Format {
        path: path.to_path_buf(),
        message: e.to_string(),
    })?;
    crate::run::replace_atomic(path, |tmp| std::fs::write(tmp, &bytes)).map_err(io)
}

/// Reads only the metadata (to learn which env and policy to build).
pub fn read_meta(path: &Path) -> Result<Meta, CheckpointError> {
    let bytes = std::fs::read(path).map_err(|err| CheckpointError::Io {
        path: path.to_path_buf(),
        err,
    })?;
    let (_, md) = SafeTensors::read_metadata(&bytes).map_err(|e| CheckpointError::Format {
        path: path.to_path_buf(),
        message: e.to_string(),
    })?;
    parse_meta(path, md.metadata().as_ref())
}

fn parse_meta(path: &Path, md: Option<&HashMap<String, String>>) -> Result<Meta, CheckpointError> {
    let get = |key: &str| -> Result<String, CheckpointError> {
        md.and_then(|m| m.get(key).cloned())
            .ok_or_else(|| CheckpointError::Meta {
                path: path.to_path_buf(),
                key: key.into(),
            })
    };
    let num = |key: &str| -> Result<u64, CheckpointError> {
        get(key)?.parse().map_err(|_| CheckpointError::Meta {
            path: path.to_path_buf(),
            key: key.into(),
        })
    };
    Ok(Meta {
        env: get("env")?,
        policy: get("policy")?,
        k: num("k")? as usize,
        head: get("head")?,
        step: num("step")?,
        iteration: num("iteration")?,
        version: get("ganglion_version")?,
        config: get("config")?,
    })
}

/// Reads a checkpoint and checks it against the policy `layout` and observation width.
pub fn load(
    path: &Path,
    layout: &ParamLayout,
    obs_dim: usize,
) -> Result<Checkpoint, CheckpointError> {
    let p = || path.to_path_buf();
    let bytes = std::fs::read(path).map_err(|err| CheckpointError::Io { path: p(), err })?;
    let st = SafeTensors::deserialize(&bytes).map_err(|e| CheckpointError::Format {
        path: p(),
        message: e.to_string(),
    })?;
    let (_, md) = SafeTensors::read_metadata(&bytes).map_err(|e| CheckpointError::Format {
        path: p(),
        message: e.to_string(),
    })?;
    let meta = parse_meta(path, md.metadata().as_ref())?;
    let want_sum = md
        .metadata()
        .as_ref()
        .and_then(|m| m.get("checksum"))
        .and_then(|s| u64::from_str_radix(s, 16).ok())
        .ok_or_else(|| CheckpointError::Meta {
            path: p(),
            key: "checksum".into(),
        })?;
    let mut found: Vec<(String, Dtype, Vec<usize>, Vec<u8>)> = st
        .tensors()
        .into_iter()
        .map(|(n, v)| (n, v.dtype(), v.shape().to_vec(), v.data().to_vec()))
        .collect();
    found.sort_by(|a, b| a.0.cmp(&b.0));
    if checksum(&found) != want_sum {
        return Err(CheckpointError::Checksum { path: p() });
    }
    let map: BTreeMap<String, (Dtype, Vec<usize>, Vec<u8>)> = found
        .into_iter()
        .map(|(n, d, s, b)| (n, (d, s, b)))
        .collect();
    let take =
        |name: &str, dtype: Dtype, shape: Option<Vec<usize>>| -> Result<Vec<u8>, CheckpointError> {
            let (d, s, b) = map
                .get(name)
                .ok_or_else(|| CheckpointError::MissingTensor {
                    path: p(),
                    name: name.into(),
                })?;
            let shape_ok = match &shape {
                Some(want) => want == s,
                None => s.len() == 1,
            };
            if *d != dtype || !shape_ok {
                let want = shape.unwrap_or_else(|| s.clone());
                return Err(CheckpointError::Shape {
                    path: p(),
                    name: name.into(),
                    detail: format!("has shape {s:?} ({d:?}), expected {want:?} ({dtype:?})"),
                });
            }
            Ok(b.clone())
        };
    let f32s = |b: Vec<u8>| -> Vec<f32> {
        b.chunks_exact(4)
            .map(|c| f32::from_le_bytes(c.try_into().expect("4 bytes")))
            .collect()
    };
    let f64s = |b: Vec<u8>| -> Vec<f64> {
        b.chunks_exact(8)
            .map(|c| f64::from_le_bytes(c.try_into().expect("8 bytes")))
            .collect()
    };
    let u64s = |b: Vec<u8>| -> Vec<u64> {
        b.chunks_exact(8)
            .map(|c| u64::from_le_bytes(c.try_into().expect("8 bytes")))
            .collect()
    };

    let mut params = vec![0.0f32; layout.len()];
    for e in layout.entries() {
        let name = format!("params.{}", e.name);
        let v = f32s(take(&name, Dtype::F32, Some(e.shape.clone()))?);
        params[e.offset..e.offset + e.len()].copy_from_slice(&v);
    }
    let known: Vec<String> = layout
        .entries()
        .iter()
        .map(|e| format!("params.{}", e.name))
        .collect();
    if let Some(extra) = map
        .keys()
        .find(|n| n.starts_with("params.") && !known.contains(n))
    {
        return Err(CheckpointError::ExtraTensor {
            path: p(),
            name: extra.clone(),
        });
    }
    let stats = |name: &str, dim: Option<usize>| -> Result<RunningStats, CheckpointError> {
        let mean = f64s(take(
            &format!("{name}.mean"),
            Dtype::F64,
            dim.map(|d| vec![d]),
        )?);
        let var = f64s(take(
            &format!("{name}.var"),
            Dtype::F64,
            Some(vec![mean.len()]),
        )?);
        let count = f64s(take(&format!("{name}.count"), Dtype::F64, Some(vec![1]))?)[0];
        Ok(RunningStats { mean, var, count })
    };
    let obs_stats = stats("obs_norm", Some(obs_dim))?;
    let ret_stats = stats("ret_norm", Some(1))?;
    let ret_acc = f64s(take("ret_acc", Dtype::F64, None)?);
    let adam = Adam {
        m: f32s(take("adam.m", Dtype::F32, Some(vec![layout.len()]))?),
        v: f32s(take("adam.v", Dtype::F32, Some(vec![layout.len()]))?),
        t: u64s(take("adam.t", Dtype::U64, Some(vec![1]))?)[0],
        eps: f32s(take("adam.eps", Dtype::F32, Some(vec![1]))?)[0],
    };
    let (mut rest, mut rest_f32) = (BTreeMap::new(), BTreeMap::new());
    for (name, (d, _, b)) in &map {
        let extra = ["rng.", "envs.", "lr."].iter().any(|p| name.starts_with(p));
        match d {
            Dtype::U64 if extra => {
                rest.insert(name.clone(), u64s(b.clone()));
            }
            Dtype::F32 if extra => {
                rest_f32.insert(name.clone(), f32s(b.clone()));
            }
            _ => {}
        }
    }
    Ok(Checkpoint {
        meta,
        params,
        obs_stats,
        ret_stats,
        ret_acc,
        adam,
        u64s: rest,
        f32s: rest_f32,
    })
}
