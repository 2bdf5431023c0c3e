//! The tracker's per-sample extras ([`PoseSample::extra`](crate::device::PoseSample)) as
//! episode columns: `fastumi/extra/tracker_<name>`, one value per raw tracker sample,
//! aligned with `fastumi/tracker/time_s`; NaN where a sample did not carry the name.
//! Two names mean something to the recorder and the quality checks:
//! [`PoseSample::DROPPED_BEFORE`](crate::device::PoseSample::DROPPED_BEFORE) (summed into
//! the episode's `poses_lost_by_device`) and
//! [`PoseSample::RELOCALIZED`](crate::device::PoseSample::RELOCALIZED).

use std::collections::BTreeMap;

use crate::device::PoseSample;
use crate::episode::Column;

/// The prefix of every tracker extra column.
pub const PREFIX: &str = "tracker_";

/// Collects the extras of the samples kept, in arrival order.
#[derive(Debug, Default)]
pub(crate) struct ExtraRows {
    rows: Vec<Vec<(&'static str, f64)>>,
    lost_by_device: u64,
}

impl ExtraRows {
    /// The extras of the next kept sample.
    pub(crate) fn push(&mut self, extras: Vec<(&'static str, f64)>) {
        for (k, v) in &extras {
            if *k == PoseSample::DROPPED_BEFORE && v.is_finite() && *v > 0.0 {
                self.lost_by_device = self.lost_by_device.saturating_add(*v as u64);
            }
        }
        self.rows.push(extras);
    }

    /// Poses the device says it lost before the kept samples.
    pub(crate) fn lost_by_device(&self) -> u64 {
        self.lost_by_device
    }

    /// The columns, rows reordered by `order` (indices into the pushed rows); empty when
    /// no sample carried an extra.
    pub(crate) fn columns(&self, order: &[usize]) -> BTreeMap<String, Column> {
        let mut names: Vec<&'static str> = Vec::new();
        for row in &self.rows {
            for (k, _) in row {
                if !names.contains(k) {
                    names.push(k);
                }
            }
        }
        names
            .into_iter()
            .map(|name| {
                let data: Vec<f64> = order
                    .iter()
                    .map(|&i| {
                        self.rows
                            .get(i)
                            .and_then(|r| r.iter().find(|(k, _)| *k == name))
                            .map_or(f64::NAN, |(_, v)| *v)
                    })
                    .collect();
                (
                    format!("{PREFIX}{name}"),
                    Column::F64 {
                        shape: vec![data.len()],
                        data,
                    },
                )
            })
            .collect()
    }
}

/// An extra column as a spool keeps it (f64 bit patterns, so NaN and every value survive
/// JSON unchanged).
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub(crate) struct SpoolColumn {
    name: String,
    shape: Vec<usize>,
    bits: Vec<u64>,
}

/// The episode's f64 extra columns for a spool (the recorder writes no other kind).
pub(crate) fn to_spool(extra: &BTreeMap<String, Column>) -> Vec<SpoolColumn> {
    extra
        .iter()
        .filter_map(|(name, c)| match c {
            Column::F64 { shape, data } => Some(SpoolColumn {
                name: name.clone(),
                shape: shape.clone(),
                bits: data.iter().map(|v| v.to_bits()).collect(),
            }),
            _ => None,
        })
        .collect()
}

/// The columns back from a spool.
pub(crate) fn from_spool(cols: Vec<SpoolColumn>) -> BTreeMap<String, Column> {
    cols.into_iter()
        .map(|c| {
            (
                c.name,
                Column::F64 {
                    shape: c.shape,
                    data: c.bits.into_iter().map(f64::from_bits).collect(),
                },
            )
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn extras_become_aligned_columns_and_drops_are_summed() {
        let mut x = ExtraRows::default();
        x.push(vec![
            ("mapper_confidence", 3.0),
            (PoseSample::DROPPED_BEFORE, 0.0),
        ]);
        x.push(vec![(PoseSample::DROPPED_BEFORE, 2.0)]);
        x.push(vec![
            ("mapper_confidence", 1.0),
            (PoseSample::DROPPED_BEFORE, 1.0),
        ]);
        assert_eq!(x.lost_by_device(), 3);
        let cols = x.columns(&[2, 0, 1]);
        let Some(Column::F64 { data, shape }) = cols.get("tracker_mapper_confidence") else {
            panic!("{cols:?}");
        };
        assert_eq!(shape, &vec![3]);
        assert_eq!(data[..2], [1.0, 3.0]);
        assert!(data[2].is_nan());
        assert!(cols.contains_key("tracker_dropped_before"));
        assert!(ExtraRows::default().columns(&[]).is_empty());
        let back = from_spool(to_spool(&cols));
        assert_eq!(format!("{back:?}"), format!("{cols:?}"), "NaN included");
    }
}
