//! Running mean/std normaliser of baselines' HER (`FETCH_SPEC.md` §2.2): statistics over
//! all data seen (not an EMA), std = sqrt(max(eps^2, var)), inputs clipped raw at
//! `clip_obs` before the statistics and normalised values clipped at `clip`.
use mamic_nn::checkpoint::{Array, Checkpoint, CheckpointError};
use serde::{Deserialize, Serialize};
use std::path::Path;

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Normalizer {
    size: usize,
    eps: f64,
    clip: f64,
    clip_obs: f64,
    sum: Vec<f64>,
    sum_sq: Vec<f64>,
    count: f64,
    mean: Vec<f64>,
    std: Vec<f64>,
}

impl Normalizer {
    pub fn new(size: usize, eps: f64, clip: f64, clip_obs: f64) -> Self {
        Normalizer {
            size,
            eps,
            clip,
            clip_obs,
            sum: vec![0.0; size],
            sum_sq: vec![0.0; size],
            count: 0.0,
            mean: vec![0.0; size],
            std: vec![1.0; size],
        }
    }

    pub fn size(&self) -> usize {
        self.size
    }
    pub fn mean(&self) -> &[f64] {
        &self.mean
    }
    pub fn std(&self) -> &[f64] {
        &self.std
    }
    pub fn count(&self) -> f64 {
        self.count
    }

    /// Adds rows (flattened, `size` values each) to the statistics and recomputes mean/std.
    pub fn update(&mut self, rows: &[f64]) {
        assert_eq!(
            rows.len() % self.size,
            0,
            "normaliser rows must have {} values",
            self.size
        );
        for row in rows.chunks_exact(self.size) {
            for (j, &x) in row.iter().enumerate() {
                let x = x.clamp(-self.clip_obs, self.clip_obs);
                self.sum[j] += x;
                self.sum_sq[j] += x * x;
            }
            self.count += 1.0;
        }
        let n = self.count.max(1.0);
        for j in 0..self.size {
            let mean = self.sum[j] / n;
            let var = self.sum_sq[j] / n - mean * mean;
            self.mean[j] = mean;
            self.std[j] = (self.eps * self.eps).max(var).sqrt();
        }
    }

    /// Normalises one value of component j.
    #[inline]
    pub fn normalize_one(&self, j: usize, x: f64) -> f32 {
        let x = x.clamp(-self.clip_obs, self.clip_obs);
        ((x - self.mean[j]) / self.std[j]).clamp(-self.clip, self.clip) as f32
    }

    /// Normalises a row into `out` (same length).
    pub fn normalize_into(&self, row: &[f64], out: &mut [f32]) {
        for (j, (&x, o)) in row.iter().zip(out.iter_mut()).enumerate() {
            *o = self.normalize_one(j, x);
        }
    }

    /// Saves the statistics as `{prefix}.{sum,sum_sq,mean,std}` [size] (float64) and the
    /// settings and count as the metadata `{prefix}`: a reader normalises with
    /// clip((clip(x, ±clip_obs) - mean) / std, ±clip).
    pub fn save_into(&self, checkpoint: &mut Checkpoint, prefix: &str) {
        for (name, values) in [
            ("sum", &self.sum),
            ("sum_sq", &self.sum_sq),
            ("mean", &self.mean),
            ("std", &self.std),
        ] {
            checkpoint.put_flat(&format!("{prefix}.{name}"), Array::F64(values.clone()));
        }
        checkpoint.put_meta(
            prefix,
            serde_json::json!({
                "size": self.size, "eps": self.eps, "clip": self.clip,
                "clip_obs": self.clip_obs, "count": self.count,
            }),
        );
    }

    /// Loads what `save_into` saved into a normaliser like `fresh` (the one the config
    /// makes): its size, which `needs` needs ("the config's scene"), and its settings
    /// must be the file's. A file whose statistics disagree with its own config is
    /// refused here, naming the tensor or the setting.
    pub fn load_from(
        checkpoint: &Checkpoint,
        prefix: &str,
        fresh: &Normalizer,
        needs: &str,
        path: &Path,
    ) -> std::result::Result<Self, CheckpointError> {
        #[derive(Deserialize)]
        struct Meta {
            size: usize,
            eps: f64,
            clip: f64,
            clip_obs: f64,
            count: f64,
        }
        let meta: Meta = checkpoint.meta(path, prefix)?;
        let size = fresh.size;
        let bad = |message: String| CheckpointError {
            path: path.into(),
            message: format!("metadata `{prefix}`: {message}"),
        };
        if meta.size != size {
            return Err(bad(format!("size {}; {needs} needs {size}", meta.size)));
        }
        // Bit for bit: the file's settings are its config's, parsed from the same JSON.
        for (setting, theirs, ours) in [
            ("eps", meta.eps, fresh.eps),
            ("clip", meta.clip, fresh.clip),
            ("clip_obs", meta.clip_obs, fresh.clip_obs),
        ] {
            if theirs.to_bits() != ours.to_bits() {
                return Err(bad(format!(
                    "{setting} {theirs}, but the config's normalizer.{setting} is {ours}"
                )));
            }
        }
        let vector = |name: &str| -> std::result::Result<Vec<f64>, CheckpointError> {
            let name = format!("{prefix}.{name}");
            checkpoint.check_shape(path, &name, &[size], needs)?;
            Ok(checkpoint.f64(path, &name)?.to_vec())
        };
        Ok(Normalizer {
            size,
            eps: meta.eps,
            clip: meta.clip,
            clip_obs: meta.clip_obs,
            sum: vector("sum")?,
            sum_sq: vector("sum_sq")?,
            count: meta.count,
            mean: vector("mean")?,
            std: vector("std")?,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn statistics_match_the_definition() {
        let mut n = Normalizer::new(2, 0.01, 5.0, 200.0);
        n.update(&[1.0, 10.0, 3.0, 10.0]);
        n.update(&[5.0, 10.0]);
        assert_eq!(n.count(), 3.0);
        assert!((n.mean()[0] - 3.0).abs() < 1e-12);
        let var0: f64 = (4.0 + 0.0 + 4.0) / 3.0;
        assert!((n.std()[0] - var0.sqrt()).abs() < 1e-12);
        // Constant component: std floors at eps.
        assert!((n.std()[1] - 0.01).abs() < 1e-12);
        // Normalised values are clipped at 5; raw values at 200 before that.
        assert_eq!(n.normalize_one(1, 11.0), 5.0);
        assert!((n.normalize_one(0, 3.0 + var0.sqrt()) - 1.0).abs() < 1e-6);
        let mut m = Normalizer::new(1, 0.01, 5.0, 200.0);
        m.update(&[1e6, -1e6]);
        assert_eq!(m.mean()[0], 0.0);
        assert!((m.std()[0] - 200.0).abs() < 1e-9);
    }
}
