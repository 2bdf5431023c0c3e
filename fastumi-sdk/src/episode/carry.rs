//! Rewriting an episode's tables while its image chunks are copied as stored (still
//! compressed), for conversions that change poses but not pixels.
//!
//! How: `hdf5_pure::repack` copies every object of the source except the two tables, and it
//! streams chunked datasets chunk by chunk without decoding them (its "verbatim" path: the
//! filter pipeline message and each chunk's bytes are reused as they are). The new tables and
//! root attributes are then added with the crate's in-place editor (`File::open_rw`, staged
//! edits, one commit). The crate has no public "write this pre-compressed chunk" call
//! (its chunk-copying builder is crate-private), so this is the one public route to it.
//!
//! When the images cannot be copied (a resize or a channel-order change is asked for) the
//! caller decodes and re-encodes them through [`super::write_episode`] instead;
//! [`verbatim_blocker`] says why.

use std::collections::BTreeMap;
use std::path::Path;

use hdf5_pure as h5;

use super::{AttrValue, EpisodeReader, QposLayout, Table, WriteOptions, temp_path};
use crate::error::{Error, Result};

const QPOS: &str = "observations/qpos";
const ACTION: &str = "action";

/// Why the images of `source` cannot be copied chunk for chunk when written with
/// `options`, or `None` when they can. Compression settings do not block a copy: copied
/// chunks keep the source's filters (the point is not to re-encode them).
pub fn verbatim_blocker(source: &EpisodeReader, options: &WriteOptions) -> Option<String> {
    let info = source.images();
    if let Some((w, h)) = options.resize
        && (w, h) != (info.width, info.height)
    {
        return Some(format!(
            "resize from {}x{} to {w}x{h} requested",
            info.width, info.height
        ));
    }
    if options.order != info.order {
        return Some(format!(
            "channel order {} requested, the source is {}",
            options.order.name(),
            info.order.name()
        ));
    }
    None
}

fn to_h5(v: &AttrValue) -> h5::AttrValue {
    match v {
        AttrValue::Int(i) => h5::AttrValue::I64(*i),
        AttrValue::Float(f) => h5::AttrValue::F64(*f),
        AttrValue::Text(s) => h5::AttrValue::VarLenString(s.clone()),
        AttrValue::Floats(v) => h5::AttrValue::F64Array(v.clone()),
        AttrValue::Ints(v) => h5::AttrValue::I64Array(v.clone()),
    }
}

/// The same dataset attributes the regular writer puts on a table.
fn table_into(b: &mut h5::DatasetBuilder, t: &Table) {
    let text = |s: &str| h5::AttrValue::VarLenString(s.to_string());
    b.with_f64_data(&t.data)
        .with_shape(&[t.rows() as u64, t.columns as u64]);
    b.set_attr("layout", text(t.layout.name()));
    if matches!(t.layout, QposLayout::Pose | QposLayout::PoseGripper) {
        b.set_attr("columns", text("x,y,z,qx,qy,qz,qw"));
        b.set_attr("quaternion_order", text("xyzw"));
        b.set_attr("units", text("m"));
    }
}

/// Writes `dest`: a copy of the episode file `source` whose image chunks are copied as
/// stored, with `observations/qpos` and `action` replaced by `qpos` and `action` and the
/// root attributes in `root_attrs` set (added or replaced; the others are kept). Like
/// [`super::write_episode`], the file appears under its name only when complete
/// (`<dest>.tmp`, fsync when `fsync`, rename).
pub fn write_with_source_images(
    source: &Path,
    dest: &Path,
    qpos: &Table,
    action: &Table,
    root_attrs: &BTreeMap<String, AttrValue>,
    fsync: bool,
) -> Result<()> {
    let context = || {
        format!(
            "copying the images of {} into {}",
            source.display(),
            dest.display()
        )
    };
    let tmp = temp_path(dest);
    crate::atomic::write_with(dest, &tmp, fsync, |tmp| {
        // The latest format keeps the editor below bounded in memory (an older-format
        // file, e.g. h5py's default, would be mirrored whole in memory to be edited).
        let options = h5::RepackOptions::new()
            .drop_path(QPOS)
            .drop_path(ACTION)
            .with_libver_bounds(h5::LibVer::V110, h5::LibVer::V114);
        h5::repack(source, tmp, &options)
            .map_err(|e| Error::invalid_data(context(), format!("repack: {e}")))?;
        let file = h5::File::open_rw(tmp)
            .map_err(|e| Error::invalid_data(context(), format!("reopening for edit: {e}")))?;
        let edit =
            |what: &str, e: h5::Error| Error::invalid_data(context(), format!("{what}: {e}"));
        let obs = file
            .group("observations")
            .map_err(|e| edit("group observations", e))?;
        obs.create_dataset("qpos", |b| table_into(b, qpos))
            .map_err(|e| edit(QPOS, e))?;
        file.root()
            .create_dataset(ACTION, |b| table_into(b, action))
            .map_err(|e| edit(ACTION, e))?;
        for (k, v) in root_attrs {
            file.root()
                .set_attr(k, to_h5(v))
                .map_err(|e| edit(&format!("root attribute {k}"), e))?;
        }
        file.close().map_err(|e| edit("commit", e))
    })
}

#[cfg(test)]
mod tests {
    use std::fs::File;
    use std::io::{Read, Seek, SeekFrom};

    use super::*;
    use crate::episode::{ChannelOrder, Episode, ImageStack, read_episode, write_episode};
    use crate::geometry::pose_from_xyz_rpy;

    /// The stored (compressed) bytes of every image chunk, in index order.
    fn stored_chunks(path: &Path) -> Vec<(Vec<u64>, Vec<u8>)> {
        let f = h5::File::open(path).unwrap();
        let ds = f.dataset("observations/images/front").unwrap();
        let mut raw = File::open(path).unwrap();
        ds.chunks()
            .unwrap()
            .into_iter()
            .map(|c| {
                let mut buf = vec![0; c.storage_size as usize];
                raw.seek(SeekFrom::Start(c.address)).unwrap();
                raw.read_exact(&mut buf).unwrap();
                (c.offset, buf)
            })
            .collect()
    }

    #[test]
    fn image_chunks_are_byte_identical_and_tables_replaced() {
        let dir = std::env::temp_dir().join(format!("fastumi-carry-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).unwrap();
        let (w, h, n) = (16u32, 12u32, 5usize);
        let mut images = ImageStack::new(w, h, ChannelOrder::Bgr);
        for i in 0..n {
            let frame: Vec<u8> = (0..w * h * 3)
                .map(|k| ((k as usize * 7 + i * 31) % 251) as u8)
                .collect();
            images.push(&frame).unwrap();
        }
        let poses: Vec<_> = (0..n)
            .map(|i| pose_from_xyz_rpy([0.01 * i as f64, 0.0, 0.0], [0.0; 3]))
            .collect();
        let ep = Episode::from_poses(images, &poses, (0..n).map(|i| i as f64 * 0.05).collect());
        let src = dir.join("src.hdf5");
        let opts = WriteOptions {
            fsync: false,
            compression: Some(1),
            ..WriteOptions::default()
        };
        write_episode(&src, &ep, &opts).unwrap();

        let table = Table::new(
            8,
            QposLayout::PoseGripper,
            (0..n)
                .flat_map(|i| [0.1 * i as f64, 0.0, 0.2, 0.0, 0.0, 0.0, 1.0, 0.5])
                .collect(),
        )
        .unwrap();
        let mut attrs = BTreeMap::new();
        attrs.insert("converted_to".to_string(), AttrValue::Text("tcp".into()));
        let dst = dir.join("dst.hdf5");
        write_with_source_images(&src, &dst, &table, &table, &attrs, false).unwrap();
        assert!(!temp_path(&dst).exists());

        let before = stored_chunks(&src);
        assert_eq!(before.len(), n);
        assert_eq!(stored_chunks(&dst), before);
        let out = read_episode(&dst).unwrap();
        assert_eq!(out.images, ep.images);
        assert_eq!(out.qpos, table);
        assert_eq!(out.action, table);
        assert_eq!(out.step_time_s, ep.step_time_s);
        assert!(
            matches!(out.meta.attrs.get("converted_to"), Some(AttrValue::Text(t)) if t == "tcp")
        );

        // A source that is not an HDF5 file: a clear error, no temporary file left.
        let bad = dir.join("bad.hdf5");
        std::fs::write(&bad, b"not hdf5").unwrap();
        let e = write_with_source_images(&bad, &dir.join("o.hdf5"), &table, &table, &attrs, false)
            .unwrap_err();
        assert!(e.to_string().contains("bad.hdf5"), "{e}");
        assert!(!temp_path(&dir.join("o.hdf5")).exists());
        let _ = std::fs::remove_dir_all(&dir);
    }
}
