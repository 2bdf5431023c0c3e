//! The Open GoPro client against the simulator over 127.0.0.1: setup, settings, shutter,
//! webcam, and each fault (busy, 403, no answer, server error).

#![allow(clippy::unwrap_used)]

use fastumi_core::testing::{EVENTUALLY, eventually};
use fastumi_core::{ErrorKind, MonotonicClock};
use fastumi_gopro::sim::{GoProFault, GoProSimConfig, GoProSimulator};
use fastumi_gopro::{GoPro, GoProControlConfig, prepare_blocking};

async fn sim() -> GoProSimulator {
    GoProSimulator::start(GoProSimConfig {
        port: 0,
        ..Default::default()
    })
    .await
    .unwrap()
}

fn cfg(sim: &GoProSimulator) -> GoProControlConfig {
    GoProControlConfig {
        address: Some(sim.addr().to_string()),
        timeout_s: 0.5,
        ready_timeout_s: 2.0,
        resolution: Some("1080".into()),
        fps: Some("60".into()),
        lens: Some("linear".into()),
        hypersmooth: Some("off".into()),
        ..Default::default()
    }
}

#[tokio::test]
async fn prepare_claims_usb_control_and_applies_the_rig_settings() {
    let sim = sim().await;
    let g = GoPro::new(cfg(&sim), MonotonicClock::new()).unwrap();
    let state = g.prepare().await.unwrap();
    let st = sim.stats();
    assert!(st.wired_usb);
    assert_eq!(st.requests[0], "/gopro/camera/control/wired_usb?p=1");
    assert_eq!(st.settings.get(&2), Some(&9));
    assert_eq!(st.settings.get(&3), Some(&5));
    assert_eq!(st.settings.get(&121), Some(&4));
    assert_eq!(st.settings.get(&135), Some(&0));
    assert!(!state.busy && !state.encoding);
    assert!(state.settings.contains(&(3, 5, "60".to_string())));
    assert_eq!(state.usb_controlled, Some(true));
    let info = g.info().await.unwrap();
    assert_eq!(info["serial_number"], "C3461324698789");
}

#[tokio::test]
async fn an_unsupported_option_names_the_setting_the_option_and_what_is_supported() {
    let sim = sim().await;
    let g = GoPro::new(
        GoProControlConfig {
            fps: Some("200".into()),
            ..cfg(&sim)
        },
        MonotonicClock::new(),
    )
    .unwrap();
    let e = g.prepare().await.unwrap_err();
    assert_eq!(e.kind(), ErrorKind::Unsupported, "{e}");
    let m = e.to_string();
    assert!(m.contains("frames per second (3) = 200"), "{m}");
    assert!(m.contains("60 (#5)") && m.contains("240 (#0)"), "{m}");
}

#[tokio::test]
async fn a_busy_camera_is_waited_for_and_one_that_stays_busy_is_a_timeout() {
    let sim = sim().await;
    let g = GoPro::new(cfg(&sim), MonotonicClock::new()).unwrap();
    sim.inject(GoProFault::Busy(0.4));
    g.set_setting(2, 9).await.unwrap();
    // It polled the state while busy before setting.
    let st = sim.stats();
    let polls = st
        .requests
        .iter()
        .filter(|r| *r == "/gopro/camera/state")
        .count();
    assert!(polls >= 2, "{:?}", st.requests);
    assert_eq!(st.settings.get(&2), Some(&9));
    sim.inject(GoProFault::Busy(60.0));
    let e = g.set_setting(3, 5).await.unwrap_err();
    assert_eq!(e.kind(), ErrorKind::Timeout, "{e}");
    assert!(e.to_string().contains("still busy"), "{e}");
}

#[tokio::test]
async fn no_answer_is_a_timeout_and_a_server_error_names_the_request() {
    let sim = sim().await;
    let g = GoPro::new(cfg(&sim), MonotonicClock::new()).unwrap();
    sim.inject(GoProFault::NoAnswer(1));
    let e = g.keep_alive().await.unwrap_err();
    assert_eq!(e.kind(), ErrorKind::Timeout, "{e}");
    assert!(e.to_string().contains("/gopro/camera/keep_alive"), "{e}");
    sim.inject(GoProFault::ServerError(1));
    let e = g.keep_alive().await.unwrap_err();
    assert_eq!(e.kind(), ErrorKind::DeviceFault, "{e}");
    assert!(e.to_string().contains("HTTP 500"), "{e}");
    g.keep_alive().await.unwrap();
    // Nobody listening: a connection error.
    let addr = sim.addr().to_string();
    drop(sim);
    let g = GoPro::new(
        GoProControlConfig {
            address: Some(addr),
            ..GoProControlConfig::default()
        },
        MonotonicClock::new(),
    )
    .unwrap();
    let e = g.keep_alive().await.unwrap_err();
    assert_eq!(e.kind(), ErrorKind::Connection, "{e}");
}

#[tokio::test]
async fn shutter_and_webcam_drive_the_camera_state() {
    let sim = sim().await;
    let g = GoPro::new(cfg(&sim), MonotonicClock::new()).unwrap();
    g.shutter(true).await.unwrap();
    assert!(g.state().await.unwrap().encoding);
    g.shutter(false).await.unwrap();
    assert!(!sim.stats().encoding);
    g.set_wired_usb_control(true).await.unwrap();
    g.webcam_start(Some(12), Some(4)).await.unwrap();
    let st = sim.stats();
    assert!(
        !st.wired_usb,
        "wired control is released before webcam commands"
    );
    assert!(
        st.requests
            .iter()
            .any(|r| r == "/gopro/webcam/start?res=12&fov=4")
    );
    assert_eq!(g.webcam_status().await.unwrap().status, 2);
    g.webcam_stop().await.unwrap();
    assert_eq!(g.webcam_status().await.unwrap().status, 1);
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_rig_setup_call_keeps_the_camera_alive_until_dropped() {
    let sim = sim().await;
    let config = GoProControlConfig {
        keep_alive_s: 0.05,
        ..cfg(&sim)
    };
    let (state, guard) = tokio::task::spawn_blocking(move || prepare_blocking(&config))
        .await
        .unwrap()
        .unwrap();
    assert!(state.settings.contains(&(135, 0, "off".to_string())));
    eventually("three keep-alives", EVENTUALLY, || async {
        (sim.stats().keep_alives >= 3).then_some(())
    })
    .await
    .unwrap();
    // Dropping the guard stops and joins its thread (this would hang otherwise).
    tokio::task::spawn_blocking(move || drop(guard))
        .await
        .unwrap();
}
