//! The Open GoPro setting and status numbers a FastUMI rig needs, with their names (from
//! the Open GoPro HTTP spec, `gopro/OpenGoPro` `.openapi.json`).

/// Setting 2: video resolution.
pub const VIDEO_RESOLUTION: u32 = 2;
/// Setting 3: frames per second.
pub const FRAMES_PER_SECOND: u32 = 3;
/// Setting 121: video lens.
pub const VIDEO_LENS: u32 = 121;
/// Setting 135: Hypersmooth (stabilisation).
pub const HYPERSMOOTH: u32 = 135;

/// Status 8: busy.
pub const STATUS_BUSY: &str = "8";
/// Status 10: encoding (recording).
pub const STATUS_ENCODING: &str = "10";
/// Status 116: USB controlled.
pub const STATUS_USB_CONTROLLED: &str = "116";

const RESOLUTIONS: &[(u32, &str)] = &[
    (1, "4K"),
    (4, "2.7K"),
    (6, "2.7K 4:3"),
    (7, "1440"),
    (9, "1080"),
    (12, "720"),
    (18, "4K 4:3"),
    (24, "5K"),
    (25, "5K 4:3"),
    (26, "5.3K 8:7"),
    (27, "5.3K 4:3"),
    (28, "4K 8:7"),
    (100, "5.3K"),
];
const FPS: &[(u32, &str)] = &[
    (0, "240"),
    (1, "120"),
    (2, "100"),
    (5, "60"),
    (6, "50"),
    (8, "30"),
    (9, "25"),
    (10, "24"),
    (13, "200"),
];
const LENSES: &[(u32, &str)] = &[
    (0, "wide"),
    (2, "narrow"),
    (3, "superview"),
    (4, "linear"),
    (7, "max superview"),
    (8, "linear + horizon leveling"),
    (9, "hyperview"),
    (10, "linear + horizon lock"),
    (11, "max hyperview"),
    (12, "ultra superview"),
    (13, "ultra wide"),
    (14, "ultra linear"),
    (104, "ultra hyperview"),
];
const HYPERSMOOTH_OPTIONS: &[(u32, &str)] = &[
    (0, "off"),
    (1, "low"),
    (2, "high"),
    (3, "boost"),
    (4, "auto boost"),
    (100, "standard"),
];

fn table(setting: u32) -> &'static [(u32, &'static str)] {
    match setting {
        VIDEO_RESOLUTION => RESOLUTIONS,
        FRAMES_PER_SECOND => FPS,
        VIDEO_LENS => LENSES,
        HYPERSMOOTH => HYPERSMOOTH_OPTIONS,
        _ => &[],
    }
}

/// The setting's name.
pub fn setting_name(setting: u32) -> String {
    match setting {
        VIDEO_RESOLUTION => "video resolution (2)".into(),
        FRAMES_PER_SECOND => "frames per second (3)".into(),
        VIDEO_LENS => "video lens (121)".into(),
        HYPERSMOOTH => "hypersmooth (135)".into(),
        other => format!("setting {other}"),
    }
}

/// An option's name, or its number.
pub fn option_name(setting: u32, option: u32) -> String {
    table(setting)
        .iter()
        .find(|(id, _)| *id == option)
        .map(|(_, n)| n.to_string())
        .unwrap_or_else(|| format!("option {option}"))
}

/// The option id of a name (`"1080"`, `"60"`, `"linear"`, `"off"`), case-insensitive; a
/// plain number is taken as the id itself.
pub fn option_id(setting: u32, name: &str) -> Result<u32, String> {
    let n = name.trim();
    if let Some((id, _)) = table(setting)
        .iter()
        .find(|(_, t)| t.eq_ignore_ascii_case(n))
    {
        return Ok(*id);
    }
    if let Some(id) = n.strip_prefix('#').and_then(|s| s.parse().ok()) {
        return Ok(id);
    }
    Err(format!(
        "{} has no option {n:?}; known: {} (or #<id>)",
        setting_name(setting),
        table(setting)
            .iter()
            .map(|(_, t)| format!("{t:?}"))
            .collect::<Vec<_>>()
            .join(", ")
    ))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_and_ids_match_the_spec() {
        assert_eq!(option_id(VIDEO_RESOLUTION, "1080"), Ok(9));
        assert_eq!(option_id(FRAMES_PER_SECOND, "60"), Ok(5));
        assert_eq!(option_id(VIDEO_LENS, "Linear"), Ok(4));
        assert_eq!(option_id(HYPERSMOOTH, "off"), Ok(0));
        assert_eq!(option_id(HYPERSMOOTH, "#100"), Ok(100));
        let e = option_id(FRAMES_PER_SECOND, "61").unwrap_err();
        assert!(
            e.contains("frames per second") && e.contains("\"60\""),
            "{e}"
        );
        assert_eq!(option_name(VIDEO_LENS, 4), "linear");
        assert_eq!(option_name(VIDEO_LENS, 99), "option 99");
    }
}
