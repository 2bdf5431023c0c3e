//! The T265 tracker passes the `PoseTracker` conformance suite on a recording written by
//! librealsense's own recorder and played back through the real librealsense 2.53.1, at
//! its recorded pace. Without the library the test skips loudly (fails under CI), as the
//! playback tests do.

mod common;

use fastumi_core::testing::conformance::{self, Check, ConformanceOptions, Subject};
use fastumi_core::{MonotonicClock, Result};
use fastumi_realsense::fixtures::{demo_stream, write_bag};
use fastumi_realsense::{T265Config, T265Tracker};
use fastumi_sdk::sim::ScenarioConfig;

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_t265_conforms_to_the_tracker_suite_on_a_recording() {
    let Some(lib) = common::library() else { return };
    let dir = common::temp_dir("conformance");
    // 4 s at 200 Hz: every check (a restart included) reads well inside it.
    let poses = demo_stream(&ScenarioConfig::default(), 200.0, 4.0);
    let bag = write_bag(&lib, &dir.join("conformance.bag"), 200, &poses, &[])
        .expect("librealsense writes the recording");
    let make = || {
        let (lib, bag) = (lib.clone(), bag.clone());
        async move {
            let config = T265Config {
                bag: Some(bag),
                timeout_s: 0.5,
                ..Default::default()
            };
            let tracker = T265Tracker::with_library(config, lib, MonotonicClock::new())?;
            Result::Ok(Subject::new(tracker))
        }
    };
    // No stall injector: the tracker offers no way to hold a playback back while the file
    // stays open (the crate does not bind librealsense's playback pause), so the stall
    // check is skipped. The end of a recording, the way a playback stops delivering, is
    // reported as Connection: tests/playback.rs checks that.
    conformance::tracker(make, &ConformanceOptions::default())
        .await
        .assert_passed_skipping(&[Check::StallIsAnError]);
}
