//! `fastumi sim mini`: the RoboBaton MINI simulator of `fastumi-baton-mini`.

use std::process::ExitCode;
use std::time::Duration;

use fastumi_baton_mini::sim::{MiniFault, MiniPorts, MiniSimConfig, MiniSimulator};
use fastumi_sdk::MonotonicClock;
use fastumi_sdk::sim::ScenarioConfig;
use serde::Serialize;

use super::serve::ServeArgs;
use crate::output::CmdResult;

/// Arguments of `fastumi sim mini`.
#[derive(Debug, clap::Args)]
pub struct Args {
    #[command(flatten)]
    serve: ServeArgs,
    /// Start with the algorithm already running (a unit enabled earlier); by default it is
    /// stopped until a client sends `PUT /Algorithm/enable/4`.
    #[arg(long)]
    running: bool,
    /// Scenario seed.
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// Length of one pick-and-place cycle of the scenario (s); match the rig file's
    /// `[scenario] cycle_s` so camera and tracker follow the same demonstration.
    #[arg(long, default_value_t = 10.0)]
    cycle_s: f64,
    /// Rate of the stream channel's poses (Hz).
    #[arg(long, default_value_t = 20.0)]
    stream_rate: f64,
    /// Position drift (m/s), restarted by a reset.
    #[arg(long, default_value_t = 0.0)]
    drift: f64,
    /// A fault at a time: `AT_S:KIND[:ARG[:ARG]]`, e.g. `5:garbage:200`, `8:stall:1.5`,
    /// `12:initializing:2`, `15:disconnect`, `3:http-errcode:1:500`. Kinds: bad-checksum:N,
    /// bad-trailer:N, garbage:BYTES, stall:S, disconnect, initializing:S, jump:M,
    /// repeat-timestamp:N, http-errcode:N:CODE, http-status:N:STATUS, http-garbage:N,
    /// http-silent:N, heartbeat-silent, heartbeat-resume. Repeatable.
    #[arg(long = "fault", value_parser = parse_scheduled)]
    faults: Vec<(f64, MiniFault)>,
}

fn parse_scheduled(s: &str) -> Result<(f64, MiniFault), String> {
    let (at, spec) = s
        .split_once(':')
        .ok_or_else(|| format!("{s:?}: expected AT_S:KIND[:ARG], e.g. 5:garbage:200"))?;
    let at: f64 = at
        .parse()
        .ok()
        .filter(|t: &f64| t.is_finite() && *t >= 0.0)
        .ok_or_else(|| format!("{s:?}: {at:?} is not a time in seconds"))?;
    Ok((at, MiniFault::parse(spec)?))
}

#[derive(Serialize)]
struct Listening {
    http: String,
    odom: String,
    heartbeat: String,
}

/// Starts the simulator and serves until Ctrl-C or `--seconds`.
pub fn run(args: Args) -> CmdResult {
    args.serve.validate()?;
    if !(args.cycle_s.is_finite() && args.cycle_s > 0.0) {
        return Err(format!("--cycle-s must be > 0, got {}", args.cycle_s).into());
    }
    let config = MiniSimConfig {
        host: args.serve.host.clone(),
        ports: MiniPorts::vendor_offset(args.serve.port_offset)?,
        scenario: ScenarioConfig {
            seed: args.seed,
            cycle_s: args.cycle_s,
            ..Default::default()
        },
        stream_pose_rate_hz: args.stream_rate,
        drift_mps: args.drift,
        start_running: args.running,
        seed: args.seed,
        ..Default::default()
    };
    let rt = tokio::runtime::Runtime::new()?;
    rt.block_on(async {
        let sim = std::sync::Arc::new(MiniSimulator::start(config, MonotonicClock::new()).await?);
        for (at, fault) in args.faults.clone() {
            let sim = sim.clone();
            tokio::spawn(async move {
                tokio::time::sleep(Duration::from_secs_f64(at)).await;
                eprintln!("injecting {fault:?} at {at} s");
                sim.inject(fault);
            });
        }
        let a = sim.addrs();
        let l = Listening {
            http: a.http.to_string(),
            odom: a.odom.to_string(),
            heartbeat: a.heartbeat.to_string(),
        };
        args.serve
            .announce_and_wait(
                "RoboBaton MINI simulator",
                &l,
                &[
                    ("HTTP control + stream channel 1", l.http.clone()),
                    ("fast odometry (200 Hz)", l.odom.clone()),
                    ("heartbeat", l.heartbeat.clone()),
                ],
            )
            .await?;
        drop(sim);
        Ok::<_, Box<dyn std::error::Error + Send + Sync>>(ExitCode::SUCCESS)
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn scheduled_faults_parse() {
        assert_eq!(
            parse_scheduled("5:garbage:200"),
            Ok((5.0, MiniFault::Garbage(200)))
        );
        assert_eq!(
            parse_scheduled("0.5:disconnect"),
            Ok((0.5, MiniFault::Disconnect))
        );
        assert!(parse_scheduled("soon:disconnect").is_err());
        assert!(parse_scheduled("disconnect").is_err());
    }
}
