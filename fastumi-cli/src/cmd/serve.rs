//! What every `fastumi sim <name>` shares: where to listen and how long to serve. It lives
//! apart from `sim` (which dispatches to the simulators) so that `sim_<name>` needs nothing
//! from `sim`: no module cycle.

use std::time::Duration;

use serde::Serialize;

use crate::output::{print_json, print_table};

/// Options the arm-controller simulators share.
#[derive(Debug, clap::Args)]
pub struct ServeArgs {
    /// Address to listen on.
    #[arg(long, default_value = "127.0.0.1")]
    pub host: String,
    /// Added to every standard port, to run beside another simulator or a controller's
    /// tunnel (ports below 1024, such as the xArm's 502, need root without it).
    #[arg(long, default_value_t = 0)]
    pub port_offset: u16,
    /// Stop after this many seconds instead of waiting for Ctrl-C.
    #[arg(long)]
    pub seconds: Option<f64>,
    /// Print the addresses (and the final status) as JSON.
    #[arg(long)]
    pub json: bool,
}

impl ServeArgs {
    /// Checks `--seconds`.
    pub fn validate(&self) -> Result<(), String> {
        match self.seconds {
            Some(s) if !(s.is_finite() && s > 0.0) => {
                Err(format!("--seconds must be > 0, got {s}"))
            }
            _ => Ok(()),
        }
    }

    /// Prints where `name` listens (`sockets`: what, address; `--json`: `listening`), then
    /// waits for Ctrl-C or `--seconds`.
    pub async fn announce_and_wait<T: Serialize>(
        &self,
        name: &str,
        listening: &T,
        sockets: &[(&str, String)],
    ) -> Result<(), Box<dyn std::error::Error + Send + Sync>> {
        if self.json {
            print_json(listening)?;
        } else {
            let rows: Vec<Vec<String>> = sockets
                .iter()
                .map(|(what, addr)| vec![what.to_string(), addr.clone()])
                .collect();
            print_table(&["socket", "address"], &rows);
            eprintln!("{name} running; Ctrl-C stops it");
        }
        match self.seconds {
            Some(s) => tokio::time::sleep(Duration::from_secs_f64(s)).await,
            None => tokio::signal::ctrl_c().await?,
        }
        Ok(())
    }
}
