//! One module per subcommand.

pub mod bench;
pub mod bench_arm;
pub mod bench_ur;
pub mod bench_xarm;
pub mod calibrate_width;
pub mod check;
pub mod convert;
pub mod demo;
pub mod demo_pipeline;
pub mod devices;
pub mod export;
pub mod export_lerobot;
pub mod export_mcap;
pub mod fk;
pub mod ik;
pub mod inspect;
pub mod record;
pub mod replay;
pub mod sim;
pub mod sim_robotiq;
pub mod sim_ur;
pub mod sim_xarm;
pub mod width;
