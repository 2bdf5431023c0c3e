//! Camera control that a rig file's camera section can carry next to the camera backend's
//! own settings: `[camera.settings.gopro]` (Open GoPro over USB, crate `fastumi-gopro`).
//! `fastumi record` splits it off before the camera backend parses its settings, sets the
//! camera up before recording and keeps it awake for the session.

use fastumi_gopro::{GoProControlConfig, KeepAlive};
use fastumi_sdk::RigConfig;

/// The key of the GoPro block in `[camera.settings]`.
pub const GOPRO_KEY: &str = "gopro";

/// The rig without its camera-control block, and that block parsed.
pub fn split(mut rig: RigConfig) -> Result<(RigConfig, Option<GoProControlConfig>), String> {
    let Some(block) = rig.camera.settings.remove(GOPRO_KEY) else {
        return Ok((rig, None));
    };
    let cfg: GoProControlConfig = block
        .try_into()
        .map_err(|e: toml::de::Error| format!("[camera.settings.gopro]: {e}"))?;
    cfg.validate()
        .map_err(|e| format!("[camera.settings.gopro]: {e}"))?;
    Ok((rig, Some(cfg)))
}

/// Claims the camera, applies its settings (waiting while it is busy) and keeps it awake
/// until the returned guard is dropped; nothing without a block.
pub fn prepare(cfg: Option<&GoProControlConfig>) -> Result<Option<KeepAlive>, String> {
    let Some(cfg) = cfg else {
        return Ok(None);
    };
    let (state, guard) = fastumi_gopro::prepare_blocking(cfg).map_err(|e| e.to_string())?;
    eprintln!(
        "GoPro at {} ready: {}",
        cfg.addr().unwrap_or_default(),
        state
            .settings
            .iter()
            .map(|(id, _, name)| format!("{} {name}", fastumi_gopro::settings::setting_name(*id)))
            .collect::<Vec<_>>()
            .join(", ")
    );
    Ok(Some(guard))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_block_is_split_off_and_a_rig_without_one_is_unchanged() {
        let rig = RigConfig::from_toml_str(
            "[camera]\nbackend = \"sim\"\n[camera.settings]\nwidth = 320\n[camera.settings.gopro]\nserial = \"C3461324698789\"\nfps = \"60\"\n",
            "test",
        )
        .unwrap();
        let (rig, g) = split(rig).unwrap();
        let g = g.unwrap();
        assert_eq!(g.addr().unwrap(), "172.27.189.51:8080");
        assert!(!rig.camera.settings.contains_key("gopro"));
        assert!(rig.camera.settings.contains_key("width"));
        let (_, none) = split(RigConfig::default()).unwrap();
        assert!(none.is_none());
        let bad = RigConfig::from_toml_str(
            "[camera]\nbackend = \"sim\"\n[camera.settings.gopro]\nserail = \"1\"\n",
            "test",
        )
        .unwrap();
        let e = split(bad).unwrap_err();
        assert!(e.contains("gopro") && e.contains("serail"), "{e}");
    }
}
