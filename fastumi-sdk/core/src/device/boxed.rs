//! The four traits for boxed devices, so a program can choose a backend at run time (from a
//! rig file) and hand `Box<dyn PoseTracker>` to the same generic loops as a concrete type.

use std::time::Duration;

use async_trait::async_trait;

use super::{
    Arm, ArmModel, Camera, DeviceInfo, Frame, Gripper, GripperCommand, GripperProfile, JointState,
    PoseSample, PoseTracker, Stamped,
};
use crate::error::Result;

#[async_trait]
impl<T: PoseTracker + ?Sized> PoseTracker for Box<T> {
    fn info(&self) -> Result<DeviceInfo> {
        (**self).info()
    }
    fn nominal_rate_hz(&self) -> Result<f64> {
        (**self).nominal_rate_hz()
    }
    async fn start(&mut self) -> Result<()> {
        (**self).start().await
    }
    async fn stop(&mut self) -> Result<()> {
        (**self).stop().await
    }
    async fn next_sample(&mut self) -> Result<Stamped<PoseSample>> {
        (**self).next_sample().await
    }
    async fn reset(&mut self) -> Result<()> {
        (**self).reset().await
    }
}

#[async_trait]
impl<T: Camera + ?Sized> Camera for Box<T> {
    fn info(&self) -> Result<DeviceInfo> {
        (**self).info()
    }
    fn nominal_rate_hz(&self) -> Result<f64> {
        (**self).nominal_rate_hz()
    }
    async fn start(&mut self) -> Result<()> {
        (**self).start().await
    }
    async fn stop(&mut self) -> Result<()> {
        (**self).stop().await
    }
    async fn next_frame(&mut self) -> Result<Stamped<Frame>> {
        (**self).next_frame().await
    }
}

#[async_trait]
impl<T: Arm + ?Sized> Arm for Box<T> {
    fn info(&self) -> Result<DeviceInfo> {
        (**self).info()
    }
    fn model(&self) -> Result<ArmModel> {
        (**self).model()
    }
    fn control_period(&self) -> Result<Duration> {
        (**self).control_period()
    }
    async fn connect(&mut self) -> Result<()> {
        (**self).connect().await
    }
    async fn enable(&mut self) -> Result<()> {
        (**self).enable().await
    }
    async fn disable(&mut self) -> Result<()> {
        (**self).disable().await
    }
    async fn disconnect(&mut self) -> Result<()> {
        (**self).disconnect().await
    }
    async fn joint_state(&mut self) -> Result<Stamped<JointState>> {
        (**self).joint_state().await
    }
    async fn servo_joints(&mut self, positions: &[f64]) -> Result<()> {
        (**self).servo_joints(positions).await
    }
    async fn stop(&mut self) -> Result<()> {
        (**self).stop().await
    }
}

#[async_trait]
impl<T: Gripper + ?Sized> Gripper for Box<T> {
    fn info(&self) -> Result<DeviceInfo> {
        (**self).info()
    }
    fn profile(&self) -> Result<GripperProfile> {
        (**self).profile()
    }
    async fn connect(&mut self) -> Result<()> {
        (**self).connect().await
    }
    async fn activate(&mut self) -> Result<()> {
        (**self).activate().await
    }
    async fn disconnect(&mut self) -> Result<()> {
        (**self).disconnect().await
    }
    async fn width(&mut self) -> Result<Stamped<f64>> {
        (**self).width().await
    }
    async fn command(&mut self, command: GripperCommand) -> Result<()> {
        (**self).command(command).await
    }
}
