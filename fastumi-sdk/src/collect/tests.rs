use std::path::PathBuf;

use super::*;
use crate::clock::{SimClock, sim_runtime};
use crate::episode::{EpisodeReader, read_episode};
use crate::sim::{SimCamera, SimRig, SimRigConfig, SimTracker};

/// A fresh directory under the temp dir, deleted when the test ends (pass or fail): the
/// disk is shared, and these hold episode files.
struct Scratch(PathBuf);

impl std::ops::Deref for Scratch {
    type Target = PathBuf;
    fn deref(&self) -> &PathBuf {
        &self.0
    }
}

impl Drop for Scratch {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.0);
    }
}

fn scratch(name: &str) -> Scratch {
    let d = std::env::temp_dir().join(format!("fastumi-collect-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    Scratch(d)
}

fn rig_config(quiet: bool) -> SimRigConfig {
    let mut c = SimRigConfig::default();
    c.camera.width = 320;
    c.camera.height = 180;
    if quiet {
        c.tracker.noise_position_m = 0.0;
        c.tracker.noise_rotation_rad = 0.0;
        c.tracker.drift_mps = 0.0;
        c.tracker.drift_yaw_radps = 0.0;
    }
    c
}

fn quick_config(duration_s: f64) -> CollectConfig {
    CollectConfig {
        duration_s: Some(duration_s),
        sim: true,
        write: WriteOptions {
            compression: Some(1),
            fsync: false,
            ..Default::default()
        },
        ..Default::default()
    }
}

type SimRecorder = Recorder<SimTracker<SimClock>, SimCamera<SimClock>, SimClock>;

fn recorder(
    rig: SimRigConfig,
    cfg: CollectConfig,
    dir: &std::path::Path,
) -> (SimRecorder, std::sync::Arc<crate::sim::Scenario>) {
    let clock = SimClock::auto();
    let rig = SimRig::new(&rig, clock.clone()).unwrap();
    let scenario = rig.scenario.clone();
    (
        Recorder::new(rig.tracker, rig.camera, clock, cfg, dir).unwrap(),
        scenario,
    )
}

#[test]
fn interpolated_poses_match_ground_truth_at_every_frame() {
    let dir = scratch("sync");
    let rt = sim_runtime().unwrap();
    rt.block_on(async {
        let (mut rec, scenario) = recorder(rig_config(true), quick_config(3.0), &dir);
        rec.start().await.unwrap();
        let s0 = rec.started_at().unwrap();
        let control = Control::new();
        // Start mid-stream so the episode's clock and the devices' differ.
        tokio::time::sleep(Duration::from_millis(737)).await;
        let sum = rec.record_episode(&control, &mut |_| {}).await.unwrap();
        assert!(sum.complete, "{:?}", sum.incomplete_reason);
        assert_eq!(sum.sync.rate_hz, 20.0);
        assert_eq!(sum.sync.frames_dropped + sum.sync.poses_dropped, 0);
        assert!((58..=61).contains(&sum.steps), "{} steps", sum.steps);
        let writes = rec.finish().await.unwrap();
        assert!(writes.iter().all(|w| w.error.is_none()), "{writes:?}");

        let ep = read_episode(&sum.path).unwrap();
        let poses = ep.poses().unwrap();
        let (mut worst_mm, mut worst_deg) = (0.0f64, 0.0f64);
        for (p, t) in poses.iter().zip(&ep.step_time_s) {
            let truth = scenario.pose_at(ep.meta.start_time_s + t - s0.as_secs_f64());
            worst_mm = worst_mm.max((p.translation.vector - truth.translation.vector).norm() * 1e3);
            worst_deg = worst_deg.max(p.rotation.angle_to(&truth.rotation).to_degrees());
        }
        assert!(
            worst_mm < 0.5 && worst_deg < 0.1,
            "{worst_mm} mm, {worst_deg} deg"
        );
        // Steps are 50 ms apart, every third frame.
        for w in ep.frame_sequence.windows(2) {
            assert_eq!(w[1] - w[0], 3);
        }
        let s = sum.sync.nearest_dt_s.unwrap();
        assert!(s.max <= 0.0025 + 1e-9, "{s:?}");
        assert!(sum.sync.span_s.unwrap().max <= 0.005 + 1e-9);
        let t = ep.tracker.unwrap();
        // 3 s at 200 Hz, plus up to `max_span_s` before the start and the end grace.
        assert!((600..=626).contains(&t.len()), "{}", t.len());
    });
}

#[test]
fn nearest_neighbour_is_available_and_worse_than_interpolation() {
    let dir = scratch("nearest");
    let rt = sim_runtime().unwrap();
    rt.block_on(async {
        let mut cfg = quick_config(2.0);
        cfg.pairing = Pairing::Nearest;
        // Frames that arrive 2.5 ms late sit half-way between two poses.
        let mut rig = rig_config(true);
        rig.camera.latency_s = 0.0025;
        let (mut rec, _) = recorder(rig, cfg, &dir);
        rec.start().await.unwrap();
        let sum = rec
            .record_episode(&Control::new(), &mut |_| {})
            .await
            .unwrap();
        assert_eq!(sum.sync.span_s.unwrap().max, 0.0);
        let dt = sum.sync.nearest_dt_s.unwrap();
        assert!((dt.median - 0.0025).abs() < 1e-6, "{dt:?}");
        rec.finish().await.unwrap();
        // Every stored pose is one of the raw poses, unmodified.
        let ep = read_episode(&sum.path).unwrap();
        let raw = ep.tracker.as_ref().unwrap();
        for p in ep.poses().unwrap() {
            assert!(
                raw.poses
                    .iter()
                    .any(|r| (r.translation.vector - p.translation.vector).norm() < 1e-12)
            );
        }
    });
}

#[test]
fn fixed_length_episodes_have_exactly_the_steps_asked_for() {
    let dir = scratch("fixed");
    let rt = sim_runtime().unwrap();
    rt.block_on(async {
        let mut cfg = quick_config(60.0);
        cfg.fixed_steps = Some(40);
        let (mut rec, _) = recorder(rig_config(false), cfg, &dir);
        rec.start().await.unwrap();
        let a = rec
            .record_episode(&Control::new(), &mut |_| {})
            .await
            .unwrap();
        let b = rec
            .record_episode(&Control::new(), &mut |_| {})
            .await
            .unwrap();
        assert_eq!((a.steps, b.steps), (40, 40), "{:?} {:?}", a.sync, b.sync);
        assert_eq!((a.index, b.index), (0, 1));
        rec.finish().await.unwrap();
        assert_eq!(
            EpisodeReader::open(dir.join("episode_1.hdf5"))
                .unwrap()
                .len(),
            40
        );
    });
}

#[test]
fn operator_stop_ends_the_episode_and_the_file_is_complete() {
    let dir = scratch("stop");
    let rt = sim_runtime().unwrap();
    rt.block_on(async {
        let cfg = CollectConfig {
            duration_s: None,
            ..quick_config(0.0)
        };
        let (mut rec, _) = recorder(rig_config(false), cfg, &dir);
        rec.start().await.unwrap();
        let control = Control::new();
        let c2 = control.clone();
        tokio::spawn(async move {
            tokio::time::sleep(Duration::from_millis(1500)).await;
            c2.stop();
        });
        let sum = rec.record_episode(&control, &mut |_| {}).await.unwrap();
        assert!(sum.complete);
        assert!((sum.duration_s - 1.45).abs() < 0.06, "{}", sum.duration_s);
        let w = rec.finish().await.unwrap();
        assert_eq!(w.len(), 1);
        let r = EpisodeReader::open(&sum.path).unwrap();
        assert!(r.meta().complete && r.meta().sim);
        assert!(!crate::episode::temp_path(&sum.path).exists());
    });
}

#[test]
fn a_tracker_that_stops_mid_episode_leaves_an_incomplete_file_with_the_reason() {
    let dir = scratch("tracker-stall");
    let rt = sim_runtime().unwrap();
    rt.block_on(async {
        let mut rig = rig_config(false);
        rig.tracker.stall_at_s = Some(3.0);
        let (mut rec, _) = recorder(rig, quick_config(2.0), &dir);
        rec.start().await.unwrap();
        let first = rec
            .record_episode(&Control::new(), &mut |_| {})
            .await
            .unwrap();
        assert!(first.complete);
        let second = rec
            .record_episode(&Control::new(), &mut |_| {})
            .await
            .unwrap();
        assert!(!second.complete);
        let reason = second.incomplete_reason.clone().unwrap();
        assert!(reason.contains("tracker stopped delivering"), "{reason}");
        // About one second was captured before the stall.
        assert!(
            (0.8..1.05).contains(&second.duration_s),
            "{}",
            second.duration_s
        );
        let writes = rec.finish().await.unwrap();
        assert_eq!(writes.len(), 2);
        let r = EpisodeReader::open(&second.path).unwrap();
        assert!(!r.meta().complete);
        assert_eq!(r.meta().incomplete_reason.as_deref(), Some(reason.as_str()));
        assert!(read_episode(&first.path).unwrap().meta.complete);
    });
}

#[test]
fn a_stalled_camera_leaves_an_incomplete_file_with_the_reason() {
    let dir = scratch("camera-stall");
    let rt = sim_runtime().unwrap();
    rt.block_on(async {
        let mut rig = rig_config(false);
        rig.camera.stall_at_s = Some(1.2);
        let (mut rec, _) = recorder(rig, quick_config(3.0), &dir);
        rec.start().await.unwrap();
        let sum = rec
            .record_episode(&Control::new(), &mut |_| {})
            .await
            .unwrap();
        assert!(!sum.complete);
        assert!(
            sum.incomplete_reason
                .as_deref()
                .unwrap()
                .contains("camera stalled")
        );
        assert!((22..=25).contains(&sum.steps), "{}", sum.steps);
        rec.finish().await.unwrap();
        assert!(!read_episode(&sum.path).unwrap().meta.complete);
    });
}

#[test]
fn ctrl_c_saves_what_was_captured_and_ends_the_session() {
    let dir = scratch("ctrlc");
    let rt = sim_runtime().unwrap();
    rt.block_on(async {
        let (mut rec, _) = recorder(rig_config(false), quick_config(5.0), &dir);
        rec.start().await.unwrap();
        let control = Control::new();
        let c2 = control.clone();
        tokio::spawn(async move {
            tokio::time::sleep(Duration::from_millis(2000)).await;
            c2.cancel("Ctrl-C");
        });
        let sum = rec.record_episode(&control, &mut |_| {}).await.unwrap();
        assert!(!sum.complete);
        assert!(sum.incomplete_reason.as_deref().unwrap().contains("Ctrl-C"));
        assert!(sum.steps > 30);
        let again = rec.record_episode(&control, &mut |_| {}).await.unwrap_err();
        assert_eq!(again.kind(), ErrorKind::Cancelled);
        rec.finish().await.unwrap();
        let ep = read_episode(&sum.path).unwrap();
        assert_eq!(ep.len(), sum.steps);
    });
}

#[test]
fn a_full_disk_fails_the_write_cleanly_and_stops_the_session() {
    let dir = scratch("full");
    let full = std::path::Path::new("/dev/full");
    if !full.exists() {
        eprintln!("!!!!!!!! SKIPPED: /dev/full is not available on this system !!!!!!!!");
        return;
    }
    let rt = sim_runtime().unwrap();
    rt.block_on(async {
        let (mut rec, _) = recorder(rig_config(false), quick_config(1.0), &dir);
        rec.start().await.unwrap();
        let first = rec
            .record_episode(&Control::new(), &mut |_| {})
            .await
            .unwrap();
        // Wait for the first file, then make the second one's temp file a full disk.
        while rec.writer.pending() > 0 {
            tokio::task::yield_now().await;
            std::thread::sleep(std::time::Duration::from_millis(5));
        }
        let before = std::fs::read(&first.path).unwrap();
        std::os::unix::fs::symlink(full, dir.join("episode_1.hdf5.tmp")).unwrap();
        let second = rec
            .record_episode(&Control::new(), &mut |_| {})
            .await
            .unwrap();
        while rec.writer.pending() > 0 {
            tokio::task::yield_now().await;
            std::thread::sleep(std::time::Duration::from_millis(5));
        }
        let e = rec
            .record_episode(&Control::new(), &mut |_| {})
            .await
            .unwrap_err();
        assert_eq!(e.kind(), ErrorKind::Io);
        let reports = rec.finish().await.unwrap();
        let bad = reports.iter().find(|r| r.index == 1).unwrap();
        assert!(bad.io_error, "{bad:?}");
        assert!(bad.error.as_deref().unwrap().contains("space"), "{bad:?}");
        assert!(!second.path.exists());
        assert_eq!(std::fs::read(&first.path).unwrap(), before);
        assert!(read_episode(&first.path).is_ok());
    });
}

#[test]
fn environment_validation_refuses_a_dark_room() {
    let dir = scratch("dark");
    let rt = sim_runtime().unwrap();
    rt.block_on(async {
        let mut rig = rig_config(false);
        rig.tracker.confidence_stretches = vec![crate::sim::ConfidenceStretch {
            start_s: 0.5,
            duration_s: 10.0,
            level: Confidence::Low,
        }];
        let (mut rec, _) = recorder(rig, quick_config(1.0), &dir);
        rec.start().await.unwrap();
        let e = rec.validate_environment().await.unwrap_err().to_string();
        assert!(e.contains("light"), "{e}");
        rec.finish().await.unwrap();
    });
    let rt = sim_runtime().unwrap();
    rt.block_on(async {
        let (mut rec, _) = recorder(rig_config(false), quick_config(1.0), &dir);
        rec.start().await.unwrap();
        let ok = rec.validate_environment().await.unwrap();
        assert!(ok.high_fraction >= 0.95 && ok.samples >= 399);
        rec.finish().await.unwrap();
    });
}

#[test]
fn low_confidence_stretches_are_refilled_and_flagged() {
    let dir = scratch("refill");
    let rt = sim_runtime().unwrap();
    rt.block_on(async {
        let mut rig = rig_config(true);
        rig.tracker.confidence_stretches = vec![crate::sim::ConfidenceStretch {
            start_s: 1.0,
            duration_s: 0.06,
            level: Confidence::Low,
        }];
        let (mut rec, scenario) = recorder(rig, quick_config(2.0), &dir);
        rec.start().await.unwrap();
        let s0 = rec.started_at().unwrap().as_secs_f64();
        let sum = rec
            .record_episode(&Control::new(), &mut |_| {})
            .await
            .unwrap();
        assert!((1..=2).contains(&sum.sync.poses_filled), "{:?}", sum.sync);
        assert_eq!(sum.quality.filled_steps as u64, sum.sync.poses_filled);
        rec.finish().await.unwrap();
        let ep = read_episode(&sum.path).unwrap();
        let poses = ep.poses().unwrap();
        for ((p, t), f) in poses.iter().zip(&ep.step_time_s).zip(&ep.pose_filled) {
            if *f == 1 {
                let truth = scenario.pose_at(ep.meta.start_time_s + t - s0);
                // Re-filled over 60 ms of a smooth motion: close, not exact.
                assert!((p.translation.vector - truth.translation.vector).norm() < 0.005);
            }
        }
    });
}

#[test]
fn drift_is_flagged_and_reinitialization_clears_it() {
    let dir = scratch("drift");
    let rt = sim_runtime().unwrap();
    rt.block_on(async {
        let mut rig = rig_config(true);
        rig.tracker.drift_mps = 0.004; // 4 mm/s: 40 mm after one 10 s cycle
        let cfg = quick_config(9.5);
        let (mut rec, _) = recorder(rig, cfg, &dir);
        rec.start().await.unwrap();
        let first = rec
            .record_episode(&Control::new(), &mut |_| {})
            .await
            .unwrap();
        let d = first.quality.drift.clone().unwrap();
        assert!(d.returned && d.flagged, "{d:?}");
        assert!(d.residual_mm > 20.0, "{d:?}");
        // Re-initialize at the rest pose (the scenario rests at the start of each cycle).
        tokio::time::sleep(Duration::from_millis(100)).await;
        rec.reinitialize_tracker(0.2).await.unwrap();
        let control = Control::new();
        let c2 = control.clone();
        tokio::spawn(async move {
            tokio::time::sleep(Duration::from_millis(500)).await;
            c2.stop();
        });
        let again = rec.record_episode(&control, &mut |_| {}).await.unwrap();
        let d2 = again.quality.drift.clone().unwrap();
        assert!(d2.residual_mm < d.residual_mm / 2.0, "{d2:?} vs {d:?}");
        rec.finish().await.unwrap();
    });
}

#[test]
#[allow(clippy::await_holding_lock)] // the lock is the stalled writer, held on purpose
fn a_backlog_waits_on_disk_and_never_delays_the_next_episode() {
    let dir = scratch("backlog");
    let copy = scratch("backlog-resumed");
    let rt = sim_runtime().unwrap();
    rt.block_on(async {
        let clock = SimClock::auto();
        let rig = SimRig::new(&rig_config(false), clock.clone()).unwrap();
        // The writer cannot write anything while `hold` is locked: a compressor that
        // cannot keep up at all. If a start waited for it, this would never finish.
        let hold = std::sync::Arc::new(std::sync::Mutex::new(()));
        let guard = hold.lock().unwrap();
        let mut rec = Recorder::with_writer_hold(
            rig.tracker,
            rig.camera,
            clock,
            quick_config(0.5),
            dir.clone(),
            Some(hold.clone()),
        )
        .unwrap();
        rec.start().await.unwrap();
        let mut summaries = Vec::new();
        for _ in 0..4 {
            summaries.push(
                rec.record_episode(&Control::new(), &mut |_| {})
                    .await
                    .unwrap(),
            );
        }
        assert_eq!(rec.pending_writes(), 4);
        // The backlog is on disk (not in memory): each spool holds its episode's frames.
        let spool = spool::spool_dir(&dir);
        let (complete, partial) = spool::list_spools(&spool);
        assert_eq!(complete, vec![0, 1, 2, 3]);
        assert!(partial.is_empty());
        for s in &summaries {
            assert!(s.complete && s.sync.frames_dropped == 0 && s.sync.poses_dropped == 0);
            assert!(!s.path.exists());
            // Every step's frame is in the spool, whatever its codec.
            let ep = spool::load(&spool, s.index).unwrap();
            assert_eq!(ep.images.len(), s.steps);
        }
        // What an interrupted session leaves: a copy of the spools, finished later.
        let copy_spool = spool::spool_dir(&copy);
        std::fs::create_dir_all(&copy_spool).unwrap();
        for e in std::fs::read_dir(&spool).unwrap() {
            let e = e.unwrap();
            std::fs::copy(e.path(), copy_spool.join(e.file_name())).unwrap();
        }
        drop(guard);
        let reports = rec.finish().await.unwrap();
        assert_eq!(reports.len(), 4);
        for (s, w) in summaries.iter().zip(&reports) {
            assert_eq!((w.index, w.error.as_deref()), (s.index, None));
            let ep = read_episode(&s.path).unwrap();
            assert_eq!(ep.len(), s.steps);
            assert!(ep.meta.complete);
        }
        assert_eq!(spool::list_spools(&spool), (vec![], vec![]));

        // The next recorder in a directory with leftover spools finishes them first and
        // numbers its own episodes after them.
        let clock = SimClock::auto();
        let rig = SimRig::new(&rig_config(false), clock.clone()).unwrap();
        let mut rec = Recorder::new(
            rig.tracker,
            rig.camera,
            clock,
            quick_config(0.5),
            copy.as_path(),
        )
        .unwrap();
        assert_eq!(rec.resumed_spools().0, &[0, 1, 2, 3]);
        rec.start().await.unwrap();
        let next = rec
            .record_episode(&Control::new(), &mut |_| {})
            .await
            .unwrap();
        assert_eq!(next.index, 4);
        let reports = rec.finish().await.unwrap();
        assert_eq!(reports.len(), 5);
        assert!(reports.iter().all(|w| w.error.is_none()), "{reports:?}");
        for s in &summaries {
            let a = read_episode(&s.path).unwrap();
            let b = read_episode(copy.join(format!("episode_{}.hdf5", s.index))).unwrap();
            assert_eq!(a, b);
        }
        assert_eq!(spool::list_spools(&copy_spool), (vec![], vec![]));
    });
}

#[test]
#[allow(clippy::await_holding_lock)] // the locks are stalled writers, held on purpose
fn lz4_and_raw_spools_hold_the_same_frames_and_damage_is_reported() {
    let dirs = [scratch("spool-raw"), scratch("spool-lz4")];
    let rt = sim_runtime().unwrap();
    rt.block_on(async {
        let hold = std::sync::Arc::new(std::sync::Mutex::new(()));
        let guard = hold.lock().unwrap();
        let mut loaded = Vec::new();
        let mut recs = Vec::new();
        for (dir, codec) in dirs.iter().zip([SpoolCodec::Raw, SpoolCodec::Lz4]) {
            // Same seed, same simulated start: the two cameras render the same frames.
            let clock = SimClock::auto();
            let rig = SimRig::new(&rig_config(false), clock.clone()).unwrap();
            let cfg = CollectConfig {
                spool_codec: codec,
                ..quick_config(0.6)
            };
            let mut rec = Recorder::with_writer_hold(
                rig.tracker,
                rig.camera,
                clock,
                cfg,
                dir.to_path_buf(),
                Some(hold.clone()),
            )
            .unwrap();
            rec.start().await.unwrap();
            let sum = rec
                .record_episode(&Control::new(), &mut |_| {})
                .await
                .unwrap();
            assert!(sum.steps >= 10, "{}", sum.steps);
            loaded.push(spool::load(&spool::spool_dir(dir), 0).unwrap());
            recs.push(rec);
        }
        let (raw, lz4) = (&loaded[0], &loaded[1]);
        assert_eq!(raw.images, lz4.images);
        let size = |d: &std::path::Path| {
            std::fs::metadata(spool::spool_dir(d).join("episode_0.frames"))
                .unwrap()
                .len()
        };
        let (raw_bytes, lz4_bytes) = (size(&dirs[0]), size(&dirs[1]));
        // The raw file holds every retained frame (at least the steps), the LZ4 one less.
        assert!(raw_bytes >= raw.images.data.len() as u64);
        assert!(lz4_bytes < raw_bytes, "{lz4_bytes} >= {raw_bytes}");

        // A truncated LZ4 spool, and one whose step table names a frame it does not have,
        // are clear errors.
        let spool = spool::spool_dir(&dirs[1]);
        let frames = spool.join("episode_0.frames");
        let saved = std::fs::read(&frames).unwrap();
        std::fs::write(&frames, &saved[..saved.len() - 1]).unwrap();
        let e = spool::load(&spool, 0).unwrap_err().to_string();
        assert!(e.contains("bytes, expected"), "{e}");
        // Garbage of the right length: an error or other pixels, never a panic.
        let mut garbage = saved.clone();
        for b in garbage.iter_mut().step_by(7) {
            *b ^= 0x5a;
        }
        std::fs::write(&frames, &garbage).unwrap();
        if let Ok(ep) = spool::load(&spool, 0) {
            assert_ne!(ep.images, lz4.images);
        }
        std::fs::write(&frames, &saved).unwrap();

        // Both are written to identical files once the writers may run.
        drop(guard);
        for rec in recs {
            let w = rec.finish().await.unwrap();
            assert!(w.iter().all(|w| w.error.is_none()), "{w:?}");
        }
        let a = read_episode(dirs[0].join("episode_0.hdf5")).unwrap();
        let b = read_episode(dirs[1].join("episode_0.hdf5")).unwrap();
        assert_eq!(a.images, b.images);
        assert_eq!(a.qpos, b.qpos);
    });
}

#[test]
fn the_camera_queue_budget_admits_frames_by_bytes() {
    let b = ByteBudget::new(10);
    assert!(b.try_take(4) && b.try_take(6));
    assert!(!b.try_take(1), "full");
    b.give_back(4);
    assert!(b.try_take(3) && !b.try_take(2));
    b.give_back(6);
    b.give_back(3);
    // An empty queue always lets one frame in, however large.
    assert!(b.try_take(25));
    assert!(!b.try_take(1));
    b.give_back(25);
    assert_eq!(b.queued(), 0);
}

#[test]
fn a_tight_camera_budget_drops_nothing_when_the_loop_keeps_up() {
    let dir = scratch("queue-bytes");
    let rt = sim_runtime().unwrap();
    rt.block_on(async {
        let frame = 320 * 180 * 3;
        let cfg = CollectConfig {
            frame_queue_bytes: 2 * frame as u64,
            ..quick_config(1.0)
        };
        let (mut rec, _) = recorder(rig_config(false), cfg, &dir);
        rec.start().await.unwrap();
        let sum = rec
            .record_episode(&Control::new(), &mut |_| {})
            .await
            .unwrap();
        assert_eq!(sum.sync.frames_dropped, 0, "{:?}", sum.sync);
        assert!(sum.sync.frames_received >= 59, "{:?}", sum.sync);
        rec.finish().await.unwrap();
    });
}

#[test]
fn the_simulated_operator_starts_each_episode_at_the_beginning_of_a_cycle() {
    let dir = scratch("operator");
    let rt = sim_runtime().unwrap();
    let report = rt.block_on(async {
        let mut rig = rig_config(true);
        rig.scenario.cycle_s = 3.0;
        let (rec, _) = recorder(rig, quick_config(2.5), &dir);
        let control = Control::new();
        let plan = SessionPlan {
            episodes: Some(2),
            operator_starts: true,
            validate_environment: false,
            ..Default::default()
        };
        let op = spawn_cycle_operator(control.clone(), SimClock::auto(), 3.0, Some(2));
        let report = run_session(rec, &plan, &control, &mut |_| {})
            .await
            .unwrap();
        op.abort();
        report
    });
    assert_eq!(report.episodes.len(), 2);
    for (k, w) in report.writes.iter().enumerate() {
        let ep = crate::episode::read_episode(&w.path).unwrap();
        let index = ep.meta.index.unwrap() as f64;
        // Cycles 1 and 2 (the first is left to validation), 0.1 s in, within a frame.
        let expected = 3.0 * (index + 1.0) + 0.1;
        assert!(
            (ep.meta.start_time_s - expected).abs() < 0.05,
            "write {k}: episode {index} started at {} s, expected {expected} s",
            ep.meta.start_time_s
        );
    }
}

/// A tracker that says it lost 2 poses before every 10th sample and relocalized once.
struct WithExtras<P> {
    inner: P,
    n: u64,
}

#[async_trait::async_trait]
impl<P: PoseTracker> PoseTracker for WithExtras<P> {
    fn info(&self) -> Result<DeviceInfo> {
        self.inner.info()
    }
    fn nominal_rate_hz(&self) -> Result<f64> {
        self.inner.nominal_rate_hz()
    }
    async fn start(&mut self) -> Result<()> {
        self.inner.start().await
    }
    async fn stop(&mut self) -> Result<()> {
        self.inner.stop().await
    }
    async fn next_sample(&mut self) -> Result<Stamped<crate::device::PoseSample>> {
        let mut s = self.inner.next_sample().await?;
        self.n += 1;
        let lost = if self.n % 10 == 0 { 2.0 } else { 0.0 };
        s.value
            .extra
            .push(("mapper_confidence", (self.n % 4) as f64));
        s.value
            .extra
            .push((crate::device::PoseSample::DROPPED_BEFORE, lost));
        if self.n == 100 {
            s.value
                .extra
                .push((crate::device::PoseSample::RELOCALIZED, 1.0));
        }
        Ok(s)
    }
    async fn reset(&mut self) -> Result<()> {
        self.inner.reset().await
    }
}

#[test]
fn tracker_extras_become_episode_columns_and_reported_gaps_count_as_lost() {
    let dir = scratch("extras");
    let rt = sim_runtime().unwrap();
    rt.block_on(async {
        let clock = SimClock::auto();
        let rig = SimRig::new(&rig_config(true), clock.clone()).unwrap();
        let tracker = WithExtras {
            inner: rig.tracker,
            n: 0,
        };
        let mut rec = Recorder::new(tracker, rig.camera, clock, quick_config(2.0), &*dir).unwrap();
        rec.start().await.unwrap();
        let s = rec
            .record_episode(&Control::new(), &mut |_| {})
            .await
            .unwrap();
        rec.finish().await.unwrap();
        let ep = read_episode(dir.join("episode_0.hdf5")).unwrap();
        let stream = ep.tracker.as_ref().unwrap();
        let col = |name: &str| match ep.extra.get(name) {
            Some(crate::episode::Column::F64 { data, .. }) => data.clone(),
            other => panic!("{name}: {other:?}"),
        };
        let dropped = col("tracker_dropped_before");
        let mapper = col("tracker_mapper_confidence");
        let reloc = col("tracker_relocalized");
        assert_eq!(dropped.len(), stream.len());
        assert_eq!(mapper.len(), stream.len());
        assert!(stream.len() > 300, "{}", stream.len());
        // Every sample of the episode was kept, so the sum is exactly what it reported.
        assert_eq!(s.sync.poses_received as usize, stream.len());
        assert_eq!(
            s.sync.poses_lost_by_device as f64,
            dropped.iter().sum::<f64>()
        );
        assert!(s.sync.poses_lost_by_device >= 60, "{:?}", s.sync);
        assert_eq!(reloc.iter().filter(|v| **v == 1.0).count(), 1);
        assert_eq!(
            reloc.iter().filter(|v| v.is_nan()).count(),
            stream.len() - 1
        );
        assert_eq!(s.quality.relocalizations, 1);
        assert!(s.quality.passed, "{:?}", s.quality.failures);
    });
}

#[test]
fn gaps_in_camera_sequence_numbers_are_counted_as_skipped_frames() {
    let dir = scratch("skipped");
    let rt = sim_runtime().unwrap();
    rt.block_on(async {
        let mut rig = rig_config(true);
        // Every 10th frame never arrives, as when a capture card's driver drops frames.
        rig.camera.drop_every = Some(10);
        let (mut rec, _) = recorder(rig, quick_config(2.0), &dir);
        rec.start().await.unwrap();
        let sum = rec
            .record_episode(&Control::new(), &mut |_| {})
            .await
            .unwrap();
        assert!(sum.complete, "{:?}", sum.incomplete_reason);
        assert_eq!(sum.sync.frames_dropped, 0, "{:?}", sum.sync);
        // 2 s at 60 Hz with one frame in ten missing: 9 received per gap.
        let received = sum.sync.frames_received;
        let skipped = sum.sync.frames_skipped;
        assert!(
            skipped + 1 >= received / 9 && skipped <= received / 9 + 1,
            "{skipped} skipped of {received} received"
        );
        rec.finish().await.unwrap();
    });
}
