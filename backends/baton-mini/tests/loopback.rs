//! The client against the simulator over 127.0.0.1: the normal stream and every fault the
//! simulator can inject.

#![allow(clippy::unwrap_used)] // tests fail loudly on purpose

use fastumi_baton_mini::sim::{MiniFault, MiniSimConfig, MiniSimulator};
use fastumi_baton_mini::{BatonMini, MiniConfig, PoseSource};
use fastumi_core::testing::{EVENTUALLY, Patience};
use fastumi_core::{Confidence, ErrorKind, MonotonicClock, PoseSample, PoseTracker, Stamped};

type Mini = BatonMini<MonotonicClock>;

async fn sim_with(cfg: MiniSimConfig, clock: &MonotonicClock) -> MiniSimulator {
    MiniSimulator::start(
        MiniSimConfig {
            ports: fastumi_baton_mini::sim::MiniPorts::ANY,
            ..cfg
        },
        clock.clone(),
    )
    .await
    .unwrap()
}

/// Client settings for tests: a fast heartbeat so its loss is seen in well under a second.
fn client_cfg(sim: &MiniSimulator) -> MiniConfig {
    MiniConfig {
        heartbeat_period_s: 0.05,
        sample_timeout_s: 0.3,
        ..sim.client_config()
    }
}

async fn started(_sim: &MiniSimulator, cfg: MiniConfig, clock: &MonotonicClock) -> Mini {
    let mut m = BatonMini::new(cfg, clock.clone()).unwrap();
    m.start().await.unwrap();
    m
}

/// Reads samples until `pred` holds for one (bounded), returning it.
async fn sample_where(
    m: &mut Mini,
    what: &str,
    pred: impl Fn(&Stamped<PoseSample>) -> bool,
) -> Stamped<PoseSample> {
    let mut p = Patience::new(what, EVENTUALLY);
    loop {
        if let Ok(s) = m.next_sample().await
            && pred(&s)
        {
            return s;
        }
        p.tick().await.unwrap();
    }
}

/// Reads until `next_sample` fails, returning the error.
async fn error_within(m: &mut Mini, what: &str) -> fastumi_core::Error {
    let mut p = Patience::new(what, EVENTUALLY);
    loop {
        if let Err(e) = m.next_sample().await {
            return e;
        }
        p.tick().await.unwrap();
    }
}

fn status_of(s: &Stamped<PoseSample>) -> f64 {
    s.value
        .extra
        .iter()
        .find(|(k, _)| *k == "mini_status")
        .map(|(_, v)| *v)
        .unwrap_or(f64::NAN)
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn start_logs_in_enables_the_algorithm_and_streams_200_hz_fast_odometry() {
    let clock = MonotonicClock::new();
    let sim = sim_with(MiniSimConfig::default(), &clock).await;
    let mut m = BatonMini::new(client_cfg(&sim), clock.clone()).unwrap();
    let e = m.next_sample().await.unwrap_err();
    assert_eq!(e.kind(), ErrorKind::NotEnabled);
    m.start().await.unwrap();
    let info = m.info().unwrap();
    assert_eq!(info.backend, "baton-mini");
    assert_eq!(info.serial.as_deref(), Some("MINI-SIM-0001"));
    assert_eq!(m.nominal_rate_hz().unwrap(), 200.0);
    let reqs = sim.stats().requests;
    let pos = |r: &str| {
        reqs.iter()
            .position(|x| x == r)
            .unwrap_or_else(|| panic!("{r} not in {reqs:?}"))
    };
    assert!(pos("GET /System/version ") < pos("GET /System/network "));
    assert!(pos("PUT /Algorithm/enable/4 {}") < pos(r#"PUT /Config/smart {"odom":1}"#));
    // Tracking starts at identity when the algorithm is enabled (the scenario begins with
    // half a second of rest, about the simulated initialization).
    let s = m.next_sample().await.unwrap();
    assert!(
        s.value.pose.translation.vector.norm() < 0.01,
        "{:?}",
        s.value.pose
    );
    let mut prev: Option<f64> = None;
    for _ in 0..100 {
        let s = m.next_sample().await.unwrap();
        assert_eq!(s.value.confidence, Confidence::High);
        assert_eq!(status_of(&s), 8.0);
        let d = s.device_s.unwrap();
        if let Some(p) = prev {
            assert!(d > p, "device time goes forward: {p} then {d}");
        }
        prev = Some(d);
        assert!(s.value.linear_velocity.is_some());
    }
    let st = sim.stats();
    assert!(st.odom_on && st.status == 8);
    let mut p = Patience::new("heartbeat replies", EVENTUALLY);
    while m.stats().heartbeat_replies < 2 {
        p.tick().await.unwrap();
    }
    m.stop().await.unwrap();
    assert_eq!(
        m.next_sample().await.unwrap_err().kind(),
        ErrorKind::NotEnabled
    );
    assert!(!sim.stats().odom_on, "stop switches fast odometry off");
    assert!(
        sim.stats()
            .requests
            .iter()
            .any(|r| r == r#"PUT /Config/smart {"odom":0}"#)
    );
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn bad_checksums_bad_trailers_and_garbage_cost_frames_not_the_link() {
    let clock = MonotonicClock::new();
    let sim = sim_with(MiniSimConfig::default(), &clock).await;
    let mut m = started(&sim, client_cfg(&sim), &clock).await;
    m.next_sample().await.unwrap();
    sim.inject(MiniFault::BadChecksum(5));
    sim.inject(MiniFault::Garbage(1000));
    let mut p = Patience::new("5 checksum errors and 1000 skipped bytes", EVENTUALLY);
    loop {
        let s = m.next_sample().await.unwrap();
        assert_eq!(s.value.confidence, Confidence::High);
        let st = m.stats();
        if st.odom_checksum_errors >= 5 && st.odom_skipped_bytes >= 1000 {
            break;
        }
        p.tick().await.unwrap();
    }
    sim.inject(MiniFault::BadTrailer(3));
    let mut p = Patience::new("3 trailer errors", EVENTUALLY);
    while m.stats().odom_trailer_errors < 3 {
        m.next_sample().await.unwrap();
        p.tick().await.unwrap();
    }
    let st = m.stats();
    // At least: a chance `66 10` inside a rejected frame's payload is tried and rejected
    // too, which skips no extra byte.
    assert!(st.odom_checksum_errors >= 5, "{st:?}");
    assert!(st.odom_trailer_errors >= 3, "{st:?}");
    // Each rejected frame is skipped whole; the garbage adds exactly its length.
    assert_eq!(st.odom_skipped_bytes, 1000 + 8 * 65, "{st:?}");
    for _ in 0..20 {
        assert_eq!(
            m.next_sample().await.unwrap().value.confidence,
            Confidence::High
        );
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_stall_is_a_timeout_and_the_stream_resumes_after_it() {
    let clock = MonotonicClock::new();
    let sim = sim_with(MiniSimConfig::default(), &clock).await;
    let mut m = started(&sim, client_cfg(&sim), &clock).await;
    m.next_sample().await.unwrap();
    sim.inject(MiniFault::Stall(1.0));
    let e = error_within(&mut m, "a timeout during the stall").await;
    assert_eq!(e.kind(), ErrorKind::Timeout, "{e}");
    assert!(e.to_string().contains("waiting for a pose"), "{e}");
    sample_where(&mut m, "samples after the stall", |s| {
        s.value.confidence == Confidence::High
    })
    .await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_disconnect_is_a_connection_error_naming_the_link() {
    let clock = MonotonicClock::new();
    let sim = sim_with(MiniSimConfig::default(), &clock).await;
    let mut m = started(&sim, client_cfg(&sim), &clock).await;
    m.next_sample().await.unwrap();
    sim.inject(MiniFault::Disconnect);
    let e = error_within(&mut m, "a connection error").await;
    assert_eq!(e.kind(), ErrorKind::Connection, "{e}");
    assert!(e.to_string().contains("RoboBaton MINI"), "{e}");
    // A new start reconnects.
    m.start().await.unwrap();
    m.next_sample().await.unwrap();
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn status_dropping_to_initializing_makes_poses_failed_until_it_runs_again() {
    let clock = MonotonicClock::new();
    let sim = sim_with(MiniSimConfig::default(), &clock).await;
    let mut m = started(&sim, client_cfg(&sim), &clock).await;
    sim.inject(MiniFault::Initializing(0.5));
    let s = sample_where(&mut m, "a Failed pose while initializing", |s| {
        s.value.confidence == Confidence::Failed
    })
    .await;
    assert_eq!(status_of(&s), 7.0);
    let s = sample_where(&mut m, "High again", |s| {
        s.value.confidence == Confidence::High
    })
    .await;
    assert_eq!(status_of(&s), 8.0);
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn http_errors_fail_start_with_the_uri_and_what_came_back() {
    let clock = MonotonicClock::new();
    let sim = sim_with(MiniSimConfig::default(), &clock).await;
    let cases: [(MiniFault, ErrorKind, &str); 4] = [
        (
            MiniFault::HttpErrCode(1, 500),
            ErrorKind::DeviceFault,
            "/Algorithm/enable/4",
        ),
        (
            MiniFault::HttpStatus(1, 503),
            ErrorKind::DeviceFault,
            "HTTP 503",
        ),
        (
            MiniFault::HttpGarbage(1),
            ErrorKind::Protocol,
            "/System/version",
        ),
        (
            MiniFault::HttpSilent(1),
            ErrorKind::Timeout,
            "GET /System/version",
        ),
    ];
    for (fault, kind, needle) in cases {
        sim.inject(fault);
        let mut m = BatonMini::new(
            MiniConfig {
                http_timeout_s: 0.3,
                ..client_cfg(&sim)
            },
            clock.clone(),
        )
        .unwrap();
        let e = m.start().await.unwrap_err();
        assert_eq!(e.kind(), kind, "{fault:?}: {e}");
        assert!(e.to_string().contains(needle), "{fault:?}: {e}");
        assert_eq!(
            m.next_sample().await.unwrap_err().kind(),
            ErrorKind::NotEnabled
        );
    }
    // And with the faults used up, it starts.
    let mut m = started(&sim, client_cfg(&sim), &clock).await;
    m.next_sample().await.unwrap();
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn unanswered_heartbeats_are_a_lost_link_after_three_periods() {
    let clock = MonotonicClock::new();
    let sim = sim_with(MiniSimConfig::default(), &clock).await;
    let mut m = started(&sim, client_cfg(&sim), &clock).await;
    m.next_sample().await.unwrap();
    sim.inject(MiniFault::HeartbeatSilent(true));
    let e = error_within(&mut m, "the heartbeat to be declared lost").await;
    assert_eq!(e.kind(), ErrorKind::Connection, "{e}");
    assert!(
        e.to_string().contains("no heartbeat reply for 3 periods"),
        "{e}"
    );
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn jumps_and_a_stuck_device_clock_lower_the_confidence() {
    let clock = MonotonicClock::new();
    let sim = sim_with(MiniSimConfig::default(), &clock).await;
    let mut m = started(&sim, client_cfg(&sim), &clock).await;
    m.next_sample().await.unwrap();
    sim.inject(MiniFault::PoseJump(0.5));
    sample_where(&mut m, "a Failed pose at the jump", |s| {
        s.value.confidence == Confidence::Failed
    })
    .await;
    assert_eq!(m.stats().jumps, 1);
    sample_where(&mut m, "High after the hold-off", |s| {
        s.value.confidence == Confidence::High
    })
    .await;
    sim.inject(MiniFault::RepeatTimestamp(3));
    sample_where(&mut m, "a Low pose on a repeated timestamp", |s| {
        s.value.confidence == Confidence::Low
    })
    .await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn reset_re_zeroes_the_pose_and_reinitialize_works_with_it() {
    let clock = MonotonicClock::new();
    let sim = sim_with(
        MiniSimConfig {
            motion: false,
            drift_mps: 0.5,
            noise_position_m: 0.0,
            init_s: 0.05,
            ..Default::default()
        },
        &clock,
    )
    .await;
    let mut m = started(&sim, client_cfg(&sim), &clock).await;
    // Drift carries the estimate away from the origin.
    sample_where(&mut m, "5 cm of drift", |s| {
        s.value.pose.translation.vector.norm() > 0.05
    })
    .await;
    m.reset().await.unwrap();
    assert!(
        sim.stats()
            .requests
            .iter()
            .any(|r| r == "PUT /Algorithm/reset/4 {}")
    );
    let s = m.next_sample().await.unwrap();
    // Back near the origin: only the drift since the reset (0.5 m/s for a few tens of ms).
    assert!(
        s.value.pose.translation.vector.norm() < 0.05,
        "{:?}",
        s.value.pose
    );
    assert_eq!(s.value.confidence, Confidence::High);

    // The quality module's re-initialization: the device held still passes its 2 mm
    // check and ends in a reset.
    let still = sim_with(
        MiniSimConfig {
            motion: false,
            noise_position_m: 0.0001,
            init_s: 0.05,
            ..Default::default()
        },
        &clock,
    )
    .await;
    let mut m = started(&still, client_cfg(&still), &clock).await;
    fastumi_sdk::quality::reinitialize(&mut m, &clock, 0.3)
        .await
        .unwrap();
    assert!(
        still
            .stats()
            .requests
            .iter()
            .any(|r| r == "PUT /Algorithm/reset/4 {}")
    );
    m.next_sample().await.unwrap();
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_stream_channel_source_delivers_the_slower_pose_without_fast_odometry() {
    let clock = MonotonicClock::new();
    let sim = sim_with(MiniSimConfig::default(), &clock).await;
    let mut m = started(
        &sim,
        MiniConfig {
            source: PoseSource::Stream,
            stream_rate_hz: 20.0,
            ..client_cfg(&sim)
        },
        &clock,
    )
    .await;
    assert_eq!(m.nominal_rate_hz().unwrap(), 20.0);
    let mut times = Vec::new();
    for _ in 0..10 {
        let s = m.next_sample().await.unwrap();
        assert_eq!(s.value.confidence, Confidence::High);
        times.push(s.device_s.unwrap());
    }
    let mean_dt = (times[9] - times[0]) / 9.0;
    assert!(
        (0.04..0.08).contains(&mean_dt),
        "{mean_dt} s between stream poses"
    );
    assert!(
        !sim.stats()
            .requests
            .iter()
            .any(|r| r.contains("/Config/smart"))
    );
    assert_eq!(m.stats().odom_frames, 0);
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn an_algorithm_that_never_runs_fails_start_naming_its_state() {
    let clock = MonotonicClock::new();
    let sim = sim_with(
        MiniSimConfig {
            init_s: 30.0,
            ..Default::default()
        },
        &clock,
    )
    .await;
    let mut m = BatonMini::new(
        MiniConfig {
            init_timeout_s: 0.3,
            ..client_cfg(&sim)
        },
        clock.clone(),
    )
    .unwrap();
    let e = m.start().await.unwrap_err();
    assert_eq!(e.kind(), ErrorKind::DeviceFault, "{e}");
    assert!(e.to_string().contains("stereo3_initializing"), "{e}");
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_device_reboot_drops_every_link() {
    let clock = MonotonicClock::new();
    let sim = sim_with(MiniSimConfig::default(), &clock).await;
    let mut m = started(&sim, client_cfg(&sim), &clock).await;
    m.reboot_device().await.unwrap();
    assert_eq!(
        m.next_sample().await.unwrap_err().kind(),
        ErrorKind::NotEnabled
    );
    assert_eq!(sim.stats().status, 0);
    let params = {
        let m = started(&sim, client_cfg(&sim), &clock).await;
        m.params().await.unwrap()
    };
    assert_eq!(params.get("left_cam.fx"), Some(&164.0));
}
