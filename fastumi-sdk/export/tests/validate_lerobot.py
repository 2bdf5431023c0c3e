"""Checks a LeRobot v3.0 dataset written by `fastumi export lerobot`, without torch.

argv: dataset dir, JSON list of the source episode files (in episode_index order), min PSNR.
Reads every parquet with pyarrow (schema checked), decodes every frame of every mp4 with
PyAV, looks each data row up at from_timestamp + timestamp (tolerance 1e-4 s, LeRobot's),
compares the decoded image with the episode's frame, and recomputes stats.json and the
per-episode stats with numpy.

Image quality: every decoded frame (PyAV's RGB conversion, what LeRobot's decoders use) must
reach min PSNR in RGB against the episode's frame; the worst frame is reported, with its luma
PSNR and what yuv420p alone (FFmpeg's scaler, no codec) keeps of that frame, for context.
"""
import json, sys, os
import numpy as np, pyarrow as pa, pyarrow.parquet as pq, av, h5py

root, sources, min_psnr = sys.argv[1], json.loads(sys.argv[2]), float(sys.argv[3])
info = json.load(open(os.path.join(root, "meta/info.json")))
stats = json.load(open(os.path.join(root, "meta/stats.json")))
assert info["codebase_version"] == "v3.0", info
fps = info["fps"]
assert isinstance(fps, int) and fps > 0
key = "observation.images.front"
feats = info["features"]
for k in ["observation.state", "action", key, "timestamp", "frame_index", "episode_index", "index", "task_index"]:
    assert k in feats, k
assert feats[key]["dtype"] == "video" and feats[key]["info"]["video.codec"] == "av1"
assert feats[key]["info"]["video.pix_fmt"] == "yuv420p"
H, W, C = feats[key]["shape"]
D = feats["observation.state"]["shape"][0]
assert len(feats["observation.state"]["names"]) == D

# tasks.parquet: task_index + task, with the pandas index metadata.
tasks = pq.read_table(os.path.join(root, "meta/tasks.parquet"))
assert tasks.schema.field("task_index").type == pa.int64()
assert tasks.schema.field("task").type == pa.string()
pandas_meta = json.loads(tasks.schema.metadata[b"pandas"])
assert pandas_meta["index_columns"] == ["task"], pandas_meta
task_of = dict(zip(tasks.column("task_index").to_pylist(), tasks.column("task").to_pylist()))
assert len(task_of) == info["total_tasks"]

# meta/episodes: every file (they roll over by size), each row saying which file it is in.
import glob
meta_files = sorted(glob.glob(os.path.join(root, "meta/episodes/chunk-*/file-*.parquet")))
assert meta_files and meta_files[0].endswith("chunk-000/file-000.parquet"), meta_files
parts = []
for mf in meta_files:
    t = pq.read_table(mf)
    c, f = int(mf.split("chunk-")[-1][:3]), int(mf.split("file-")[-1][:3])
    assert set(t.column("meta/episodes/chunk_index").to_pylist()) == {c}, mf
    assert set(t.column("meta/episodes/file_index").to_pylist()) == {f}, mf
    parts.append(t)
eps = pa.concat_tables(parts)
assert eps.column("episode_index").to_pylist() == list(range(len(eps)))
want_types = {"episode_index": pa.int64(), "tasks": pa.list_(pa.string()), "length": pa.int64(),
              "data/chunk_index": pa.int64(), "data/file_index": pa.int64(),
              "dataset_from_index": pa.int64(), "dataset_to_index": pa.int64(),
              f"videos/{key}/chunk_index": pa.int64(), f"videos/{key}/file_index": pa.int64(),
              f"videos/{key}/from_timestamp": pa.float64(), f"videos/{key}/to_timestamp": pa.float64()}
for c, t in want_types.items():
    assert eps.schema.field(c).type == t, (c, eps.schema.field(c).type)
eps = eps.to_pylist()
assert len(eps) == info["total_episodes"] == len(sources)
assert sum(e["length"] for e in eps) == info["total_frames"]

# Data files: schema, one row group per episode, exact timestamps, contiguous index.
rows = {}
data_files = sorted({(e["data/chunk_index"], e["data/file_index"]) for e in eps})
for (c, f) in data_files:
    path = os.path.join(root, info["data_path"].format(chunk_index=c, file_index=f))
    pf = pq.ParquetFile(path)
    s = pf.schema_arrow
    assert s.field("observation.state").type == pa.list_(pa.float32(), D), s
    assert s.field("action").type == pa.list_(pa.float32(), D), s
    assert s.field("timestamp").type == pa.float32()
    for k in ["frame_index", "episode_index", "index", "task_index"]:
        assert s.field(k).type == pa.int64(), k
    in_file = [e for e in eps if (e["data/chunk_index"], e["data/file_index"]) == (c, f)]
    assert [pf.metadata.row_group(i).num_rows for i in range(pf.num_row_groups)] == [e["length"] for e in in_file]
    t = pf.read()
    for e in in_file:
        rows[e["episode_index"]] = t.filter(pa.compute.equal(t.column("episode_index"), e["episode_index"]))
allrows = pa.concat_tables([rows[i] for i in range(len(eps))])
assert allrows.column("index").to_pylist() == list(range(info["total_frames"]))
for e in eps:
    r = rows[e["episode_index"]]
    fi = np.array(r.column("frame_index").to_pylist())
    assert list(fi) == list(range(e["length"]))
    ts = np.array(r.column("timestamp").to_pylist(), dtype=np.float32)
    assert np.array_equal(ts, (fi / fps).astype(np.float32)), "timestamp != frame_index / fps"
    assert r.column("index").to_pylist() == list(range(e["dataset_from_index"], e["dataset_to_index"]))
    assert task_of[r.column("task_index")[0].as_py()] == e["tasks"][0]
    # from/to are exact multiples of 1/fps.
    for k in ["from_timestamp", "to_timestamp"]:
        v = e[f"videos/{key}/{k}"] * fps
        assert abs(v - round(v)) < 1e-9, (k, v)
    assert abs(e[f"videos/{key}/to_timestamp"] - e[f"videos/{key}/from_timestamp"] - e["length"] / fps) < 1e-9

# Videos: decode every frame; each row's frame is found within 1e-4 s and looks like the source.
decoded = {}
for (c, f) in sorted({(e[f"videos/{key}/chunk_index"], e[f"videos/{key}/file_index"]) for e in eps}):
    path = os.path.join(root, info["video_path"].format(video_key=key, chunk_index=c, file_index=f))
    with av.open(path) as cont:
        st = cont.streams.video[0]
        assert st.codec_context.name in ("av1", "libdav1d", "libaom-av1"), st.codec_context.name
        frames = []
        for fr in cont.decode(st):
            # BT.601 (SMPTE 170M = 6) in limited range (MPEG = 1), as the encoder converted.
            assert (int(fr.colorspace), int(fr.color_range)) == (6, 1), (fr.colorspace, fr.color_range)
            frames.append((float(fr.pts * st.time_base), fr.to_ndarray(format="rgb24")))
    decoded[(c, f)] = frames
def psnr(a, b):
    mse = np.mean((a.astype(np.float64) - b.astype(np.float64)) ** 2)
    return 99.0 if mse == 0 else 10 * np.log10(255.0 ** 2 / mse)

def luma(rgb):
    r, g, b = [rgb[..., i].astype(np.float64) for i in range(3)]
    return 16 + (65.481 * r + 128.553 * g + 24.966 * b) / 255

def yuv420_round_trip(rgb):
    f = av.VideoFrame.from_ndarray(np.ascontiguousarray(rgb), format="rgb24")
    return f.reformat(format="yuv420p").reformat(format="rgb24").to_ndarray()

worst = None  # (rgb psnr, episode, frame, luma psnr, yuv420p-alone psnr)
rgb_all = []
checked = 0
img_all = []
for e, src in zip(eps, sources):
    frames = decoded[(e[f"videos/{key}/chunk_index"], e[f"videos/{key}/file_index"])]
    times = np.array([t for t, _ in frames])
    with h5py.File(src, "r") as h:
        img = h["observations/images/front"][:]
        order = h["observations/images/front"].attrs.get("channel_order", b"bgr")
        order = order.decode() if isinstance(order, bytes) else str(order)
    if order == "bgr":
        img = img[..., ::-1]
    assert img.shape[1:] == (H, W, C), (img.shape, (H, W, C))
    img_all.append(img)
    r = rows[e["episode_index"]]
    for j, ts in enumerate(r.column("timestamp").to_pylist()):
        q = e[f"videos/{key}/from_timestamp"] + ts
        k = int(np.argmin(np.abs(times - q)))
        assert abs(times[k] - q) < 1e-4, (e["episode_index"], j, times[k], q)
        dec = frames[k][1]
        rgb = psnr(dec, img[j])
        rgb_all.append(rgb)
        if worst is None or rgb < worst[0]:
            worst = (rgb, e["episode_index"], j, psnr(luma(dec), luma(img[j])),
                     psnr(yuv420_round_trip(img[j]), img[j]))
        checked += 1
assert checked == info["total_frames"]
assert worst[0] >= min_psnr, (f"episode {worst[1]} frame {worst[2]}: RGB PSNR {worst[0]:.2f} dB < {min_psnr} "
                              f"(luma {worst[3]:.2f} dB, yuv420p alone {worst[4]:.2f} dB)")

# Stats: numpy on the same data.
def np_stats(x):
    x = np.asarray(x, dtype=np.float64)
    out = {"min": x.min(0), "max": x.max(0), "mean": x.mean(0), "std": x.std(0), "count": [len(x)]}
    for name, q in [("q01", .01), ("q10", .1), ("q50", .5), ("q90", .9), ("q99", .99)]:
        out[name] = np.quantile(x, q, axis=0)
    return out

def close(name, got, want):
    got, want = np.asarray(got, dtype=np.float64).reshape(-1), np.asarray(want, dtype=np.float64).reshape(-1)
    assert got.shape == want.shape and np.allclose(got, want, rtol=1e-6, atol=1e-7), (name, got, want)

def vec(t, k):
    col = t.column(k)
    if pa.types.is_fixed_size_list(col.type):
        return np.array(col.to_pylist())
    return np.array(col.to_pylist())[:, None]

for k in ["observation.state", "action", "timestamp", "frame_index", "episode_index", "index", "task_index"]:
    want = np_stats(vec(allrows, k))
    for s, v in want.items():
        close(f"{k}/{s}", stats[k][s], v)
img = np.concatenate(img_all).reshape(-1, 3) / 255.0
want = np_stats(img)
for s, v in want.items():
    if s != "count":
        close(f"{key}/{s}", stats[key][s], v)
assert np.asarray(stats[key]["mean"]).shape == (3, 1, 1)
assert stats[key]["count"] == [info["total_frames"]]
# Per-episode stats in meta/episodes.
for e in eps:
    want = np_stats(vec(rows[e["episode_index"]], "observation.state"))
    for s, v in want.items():
        close(f"episode {e['episode_index']} state/{s}", e[f"stats/observation.state/{s}"], v)
print(f"lerobot ok: {len(eps)} episodes in {len(meta_files)} meta files, {checked} frames, {len(data_files)} data files, "
      f"{len(decoded)} video files, RGB PSNR median {np.median(rgb_all):.2f} dB, worst {worst[0]:.2f} dB "
      f"(episode {worst[1]} frame {worst[2]}; its luma {worst[3]:.2f} dB, yuv420p alone {worst[4]:.2f} dB)")
