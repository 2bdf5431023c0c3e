//! Feature statistics as LeRobot's `stats.json` holds them: `min`, `max`, `mean`, `std`
//! (population, as numpy's default), `count` and the quantiles `q01` .. `q99` with numpy's
//! default (linear) interpolation. Computed exactly, not sampled: vectors from all their
//! values, images from per-channel histograms (which also merge exactly across episodes).

use serde_json::{Value, json};

/// The quantiles LeRobot stores, with their key names.
pub const QUANTILES: [(&str, f64); 5] = [
    ("q01", 0.01),
    ("q10", 0.10),
    ("q50", 0.50),
    ("q90", 0.90),
    ("q99", 0.99),
];

/// One feature's statistics, one entry per component (vector element or colour channel).
#[derive(Debug, Clone, PartialEq)]
pub struct Stats {
    /// Per component.
    pub min: Vec<f64>,
    /// Per component.
    pub max: Vec<f64>,
    /// Per component.
    pub mean: Vec<f64>,
    /// Per component, population standard deviation.
    pub std: Vec<f64>,
    /// Per quantile of [`QUANTILES`], per component.
    pub quantiles: Vec<Vec<f64>>,
    /// Frames counted.
    pub count: u64,
}

impl Stats {
    /// The named statistics in [`Stats::keys`] order, each per component.
    pub fn values(&self) -> Vec<(&'static str, &[f64])> {
        let mut v: Vec<(&'static str, &[f64])> = vec![
            ("min", &self.min),
            ("max", &self.max),
            ("mean", &self.mean),
            ("std", &self.std),
        ];
        for ((name, _), q) in QUANTILES.iter().zip(&self.quantiles) {
            v.push((name, q));
        }
        v
    }

    /// `stats.json` entry: lists for vectors, `(C, 1, 1)` nests for images.
    pub fn to_json(&self, image: bool) -> Value {
        let shape = |v: &[f64]| -> Value {
            if image {
                Value::Array(v.iter().map(|x| json!([[x]])).collect())
            } else {
                json!(v)
            }
        };
        let mut m = serde_json::Map::new();
        for (name, v) in self.values() {
            m.insert(name.into(), shape(v));
        }
        m.insert("count".into(), json!([self.count]));
        Value::Object(m)
    }
}

fn quantile_sorted(sorted: &[f64], q: f64) -> f64 {
    let Some(last) = sorted.len().checked_sub(1) else {
        return f64::NAN;
    };
    let h = last as f64 * q;
    let lo = h.floor() as usize;
    let hi = (lo + 1).min(last);
    let (a, b) = (
        sorted.get(lo).copied().unwrap_or(f64::NAN),
        sorted.get(hi).copied().unwrap_or(f64::NAN),
    );
    a + (h - lo as f64) * (b - a)
}

/// Every value of a fixed-width vector feature (f32, as stored), per component.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct VectorStats {
    columns: Vec<Vec<f32>>,
}

impl VectorStats {
    /// Statistics of `dim`-wide rows.
    pub fn new(dim: usize) -> Self {
        VectorStats {
            columns: vec![Vec::new(); dim],
        }
    }

    /// Adds one row (extra or missing components are ignored).
    pub fn push(&mut self, row: &[f32]) {
        for (c, v) in self.columns.iter_mut().zip(row) {
            c.push(*v);
        }
    }

    /// Adds every row of `other`.
    pub fn merge(&mut self, other: &VectorStats) {
        for (c, o) in self.columns.iter_mut().zip(&other.columns) {
            c.extend_from_slice(o);
        }
    }

    /// The statistics; NaN everywhere when there is no row.
    pub fn compute(&self) -> Stats {
        let count = self.columns.first().map_or(0, |c| c.len()) as u64;
        let mut s = Stats {
            min: Vec::new(),
            max: Vec::new(),
            mean: Vec::new(),
            std: Vec::new(),
            quantiles: vec![Vec::new(); QUANTILES.len()],
            count,
        };
        for c in &self.columns {
            let mut sorted: Vec<f64> = c.iter().map(|&v| v as f64).collect();
            sorted.sort_by(f64::total_cmp);
            let n = sorted.len().max(1) as f64;
            let mean = sorted.iter().sum::<f64>() / n;
            let var = sorted.iter().map(|v| (v - mean) * (v - mean)).sum::<f64>() / n;
            s.min.push(sorted.first().copied().unwrap_or(f64::NAN));
            s.max.push(sorted.last().copied().unwrap_or(f64::NAN));
            s.mean.push(mean);
            s.std.push(var.sqrt());
            for (out, (_, q)) in s.quantiles.iter_mut().zip(QUANTILES) {
                out.push(quantile_sorted(&sorted, q));
            }
        }
        s
    }
}

/// Per-channel histograms of RGB frames.
#[derive(Debug, Clone, PartialEq)]
pub struct ImageStats {
    hist: [[u64; 256]; 3],
    frames: u64,
}

impl Default for ImageStats {
    fn default() -> Self {
        ImageStats {
            hist: [[0; 256]; 3],
            frames: 0,
        }
    }
}

impl ImageStats {
    /// Adds one interleaved RGB frame.
    pub fn push(&mut self, rgb: &[u8]) {
        let [r, g, b] = &mut self.hist;
        for px in rgb.chunks_exact(3) {
            r[px[0] as usize] += 1;
            g[px[1] as usize] += 1;
            b[px[2] as usize] += 1;
        }
        self.frames += 1;
    }

    /// Adds every frame of `other`.
    pub fn merge(&mut self, other: &ImageStats) {
        for (h, o) in self.hist.iter_mut().zip(&other.hist) {
            for (a, b) in h.iter_mut().zip(o) {
                *a += b;
            }
        }
        self.frames += other.frames;
    }

    /// The statistics per channel, scaled to [0, 1] (value / 255) as LeRobot stores them;
    /// `count` is the number of frames.
    pub fn compute(&self) -> Stats {
        let mut s = Stats {
            min: Vec::new(),
            max: Vec::new(),
            mean: Vec::new(),
            std: Vec::new(),
            quantiles: vec![Vec::new(); QUANTILES.len()],
            count: self.frames,
        };
        for h in &self.hist {
            let n: u64 = h.iter().sum();
            let nf = n.max(1) as f64;
            let mean = h
                .iter()
                .enumerate()
                .map(|(v, &c)| v as f64 * c as f64)
                .sum::<f64>()
                / nf;
            let var = h
                .iter()
                .enumerate()
                .map(|(v, &c)| (v as f64 - mean).powi(2) * c as f64)
                .sum::<f64>()
                / nf;
            // The value at sorted position k: the first level whose cumulative count exceeds k.
            let at = |k: u64| -> f64 {
                let mut cum = 0u64;
                for (v, &c) in h.iter().enumerate() {
                    cum += c;
                    if cum > k {
                        return v as f64;
                    }
                }
                f64::NAN
            };
            let first = h.iter().position(|&c| c > 0).map_or(f64::NAN, |v| v as f64);
            let last = h
                .iter()
                .rposition(|&c| c > 0)
                .map_or(f64::NAN, |v| v as f64);
            s.min.push(first / 255.0);
            s.max.push(last / 255.0);
            s.mean.push(mean / 255.0);
            s.std.push(var.sqrt() / 255.0);
            for (out, (_, q)) in s.quantiles.iter_mut().zip(QUANTILES) {
                let v = match n.checked_sub(1) {
                    None => f64::NAN,
                    Some(last) => {
                        let h = last as f64 * q;
                        let lo = h.floor() as u64;
                        let (a, b) = (at(lo), at((lo + 1).min(last)));
                        a + (h - lo as f64) * (b - a)
                    }
                };
                out.push(v / 255.0);
            }
        }
        s
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn vector_quantiles_interpolate_like_numpy() {
        let mut s = VectorStats::new(1);
        for v in [4.0f32, 1.0, 3.0, 2.0, 10.0] {
            s.push(&[v]);
        }
        let st = s.compute();
        // numpy: np.quantile([1,2,3,4,10], [.01,.1,.5,.9,.99]) = 1.04, 1.4, 3, 7.6, 9.76
        let q: Vec<f64> = st.quantiles.iter().map(|q| q[0]).collect();
        for (a, b) in q.iter().zip([1.04, 1.4, 3.0, 7.6, 9.76]) {
            assert!((a - b).abs() < 1e-9, "{q:?}");
        }
        assert_eq!(
            (st.min[0], st.max[0], st.mean[0], st.count),
            (1.0, 10.0, 4.0, 5)
        );
        assert!((st.std[0] - 10.0f64.sqrt()).abs() < 1e-12);
    }

    #[test]
    fn image_histogram_stats_match_the_same_values_as_a_vector() {
        let frames: Vec<Vec<u8>> = (0..3u8)
            .map(|k| {
                (0..12u8)
                    .map(|i| i.wrapping_mul(37).wrapping_add(k * 11))
                    .collect()
            })
            .collect();
        let mut img = ImageStats::default();
        let mut per_channel = VectorStats::new(3);
        for f in &frames {
            img.push(f);
            for px in f.chunks_exact(3) {
                per_channel.push(&[
                    px[0] as f32 / 255.0,
                    px[1] as f32 / 255.0,
                    px[2] as f32 / 255.0,
                ]);
            }
        }
        let (a, b) = (img.compute(), per_channel.compute());
        assert_eq!(a.count, 3);
        for ((name, x), (_, y)) in a.values().into_iter().zip(b.values()) {
            for (x, y) in x.iter().zip(y) {
                assert!((x - y).abs() < 1e-6, "{name}: {x} vs {y}");
            }
        }
        let j = a.to_json(true);
        assert_eq!(j["mean"].as_array().map(|v| v.len()), Some(3));
        assert!(j["q50"][0][0][0].is_number());
    }
}
