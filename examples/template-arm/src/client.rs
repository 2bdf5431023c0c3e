//! `TemplateArm`: the client, implementing `fastumi_core::Arm`.

use std::time::Duration;

use async_trait::async_trait;
use fastumi_core::{
    Arm, ArmModel, Clock, DeviceInfo, Error, JointLimits, JointState, Result, Stamped,
};
use tokio::io::{AsyncBufReadExt, AsyncWriteExt, BufReader};
use tokio::net::TcpStream;
use tokio::net::tcp::{OwnedReadHalf, OwnedWriteHalf};

use crate::config::TemplateConfig;
use crate::error::TemplateError;
use crate::protocol::{Reply, Request};

// doc:begin model
/// The template's two-joint arm, described in code (no URDF needed): the limits the
/// controller enforces, which the execution loop plans within.
pub fn template_model() -> ArmModel {
    let limits = JointLimits {
        position_min: -2.0,
        position_max: 2.0,
        velocity: 2.0,
        acceleration: 20.0,
        jerk: 400.0,
    };
    ArmModel {
        name: "template2".into(),
        joint_names: vec!["shoulder".into(), "elbow".into()],
        limits: vec![limits; 2],
        urdf: String::new(),
        base_link: "base".into(),
        tip_link: "flange".into(),
    }
}
// doc:end model

// doc:begin client
/// A client of the template controller.
pub struct TemplateArm<C> {
    config: TemplateConfig,
    model: ArmModel,
    clock: C,
    link: Option<Link>,
    enabled: bool,
}

struct Link {
    lines: tokio::io::Lines<BufReader<OwnedReadHalf>>,
    write: OwnedWriteHalf,
}

impl<C: Clock> TemplateArm<C> {
    /// Checks the settings; opens nothing until `connect`.
    pub fn new(config: TemplateConfig, model: ArmModel, clock: C) -> Result<Self> {
        config.validate()?;
        Ok(TemplateArm {
            config,
            model,
            clock,
            link: None,
            enabled: false,
        })
    }

    fn peer(&self) -> String {
        format!(
            "template controller {}:{}",
            self.config.host, self.config.port
        )
    }

    /// One request, one reply, within `reply_timeout_s`. A refusal is an error.
    async fn call(&mut self, request: Request) -> Result<Reply> {
        let peer = self.peer();
        let after = Duration::from_secs_f64(self.config.reply_timeout_s);
        let link = self
            .link
            .as_mut()
            .ok_or_else(|| Error::not_enabled(&peer, request.encode(), "connect()"))?;
        let lost = |reason: String| Error::Connection {
            device: peer.clone(),
            reason,
        };
        let line = format!("{}\n", request.encode());
        let exchange = async {
            link.write.write_all(line.as_bytes()).await?;
            link.lines.next_line().await
        };
        let reply = match tokio::time::timeout(after, exchange).await {
            Err(_) => {
                // A reply may still come; it would answer the wrong request. Drop the link.
                self.link = None;
                self.enabled = false;
                return Err(Error::Timeout {
                    op: format!("{peer}: {}", request.encode()),
                    after,
                });
            }
            Ok(Err(e)) => return Err(lost(e.to_string())),
            Ok(Ok(None)) => return Err(lost("closed the connection".into())),
            Ok(Ok(Some(line))) => Reply::parse(&line)?,
        };
        match reply {
            Reply::Err(code, message) => Err(TemplateError::Refused { code, message }.into()),
            ok => Ok(ok),
        }
    }
}

#[async_trait]
impl<C: Clock + 'static> Arm for TemplateArm<C> {
    fn info(&self) -> Result<DeviceInfo> {
        Ok(DeviceInfo {
            backend: "template".into(),
            vendor: "FastUMI SDK".into(),
            model: self.model.name.clone(),
            serial: None,
            firmware: None,
        })
    }

    fn model(&self) -> Result<ArmModel> {
        Ok(self.model.clone())
    }

    fn control_period(&self) -> Result<Duration> {
        Ok(Duration::from_millis(10))
    }

    async fn connect(&mut self) -> Result<()> {
        let addr = format!("{}:{}", self.config.host, self.config.port);
        let within = Duration::from_secs_f64(self.config.connect_timeout_s);
        let stream = match tokio::time::timeout(within, TcpStream::connect(&addr)).await {
            Ok(Ok(s)) => s,
            Ok(Err(e)) => {
                return Err(Error::Connection {
                    device: self.peer(),
                    reason: e.to_string(),
                });
            }
            Err(_) => {
                return Err(Error::Timeout {
                    op: format!("connecting to {addr}"),
                    after: within,
                });
            }
        };
        let (read, write) = stream.into_split();
        self.link = Some(Link {
            lines: BufReader::new(read).lines(),
            write,
        });
        Ok(())
    }

    async fn enable(&mut self) -> Result<()> {
        self.call(Request::Enable).await?;
        self.enabled = true;
        Ok(())
    }

    async fn disable(&mut self) -> Result<()> {
        self.enabled = false;
        if self.link.is_some() {
            self.call(Request::Disable).await?;
        }
        Ok(())
    }

    async fn disconnect(&mut self) -> Result<()> {
        self.enabled = false;
        self.link = None;
        Ok(())
    }

    async fn joint_state(&mut self) -> Result<Stamped<JointState>> {
        let Reply::State(positions) = self.call(Request::State).await? else {
            return Err(TemplateError::BadReply {
                line: "a reply to STATE without joints".into(),
            }
            .into());
        };
        // Stamped at receipt, on the rig's clock.
        let now = self.clock.now();
        self.model.check_positions(&positions)?;
        Ok(Stamped::new(
            now,
            JointState {
                positions,
                velocities: None,
            },
        ))
    }

    async fn servo_joints(&mut self, positions: &[f64]) -> Result<()> {
        if !self.enabled {
            return Err(Error::not_enabled(self.peer(), "servo_joints", "enable()"));
        }
        // Refused here, never sent: a set-point outside the model's limits.
        self.model.check_positions(positions)?;
        self.call(Request::Servo(positions.to_vec()))
            .await
            .map(|_| ())
    }

    async fn stop(&mut self) -> Result<()> {
        // Not enabled afterwards: the next set-point stream starts with `enable`.
        self.enabled = false;
        if self.link.is_none() {
            return Ok(());
        }
        self.call(Request::Stop).await.map(|_| ())
    }
}
// doc:end client
