//! The standard Huffman tables of JPEG (ITU-T T.81 Annex K.3, tables K.3 to K.6), for
//! MJPEG frames that leave them out.
//!
//! UVC capture devices commonly send MJPEG frames with no DHT segment: the MJPEG
//! convention is that a decoder uses these tables then. Pure-Rust decoders need them
//! spelled out, so [`with_huffman_tables`] splices a DHT segment holding all four in front
//! of the first scan of a frame that has none.

use std::borrow::Cow;

/// Table K.3: luminance DC, code counts per length 1..16.
const DC_LUMA_BITS: [u8; 16] = [0, 1, 5, 1, 1, 1, 1, 1, 1, 0, 0, 0, 0, 0, 0, 0];
/// Table K.4: chrominance DC, code counts per length 1..16.
const DC_CHROMA_BITS: [u8; 16] = [0, 3, 1, 1, 1, 1, 1, 1, 1, 1, 1, 0, 0, 0, 0, 0];
/// DC symbols (categories 0..11), both tables.
const DC_VALUES: [u8; 12] = [0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11];
/// Table K.5: luminance AC, code counts per length 1..16.
const AC_LUMA_BITS: [u8; 16] = [0, 2, 1, 3, 3, 2, 4, 3, 5, 5, 4, 4, 0, 0, 1, 0x7d];
/// Table K.5: luminance AC symbols in code order.
const AC_LUMA_VALUES: [u8; 162] = [
    0x01, 0x02, 0x03, 0x00, 0x04, 0x11, 0x05, 0x12, 0x21, 0x31, 0x41, 0x06, 0x13, 0x51, 0x61, 0x07,
    0x22, 0x71, 0x14, 0x32, 0x81, 0x91, 0xa1, 0x08, 0x23, 0x42, 0xb1, 0xc1, 0x15, 0x52, 0xd1, 0xf0,
    0x24, 0x33, 0x62, 0x72, 0x82, 0x09, 0x0a, 0x16, 0x17, 0x18, 0x19, 0x1a, 0x25, 0x26, 0x27, 0x28,
    0x29, 0x2a, 0x34, 0x35, 0x36, 0x37, 0x38, 0x39, 0x3a, 0x43, 0x44, 0x45, 0x46, 0x47, 0x48, 0x49,
    0x4a, 0x53, 0x54, 0x55, 0x56, 0x57, 0x58, 0x59, 0x5a, 0x63, 0x64, 0x65, 0x66, 0x67, 0x68, 0x69,
    0x6a, 0x73, 0x74, 0x75, 0x76, 0x77, 0x78, 0x79, 0x7a, 0x83, 0x84, 0x85, 0x86, 0x87, 0x88, 0x89,
    0x8a, 0x92, 0x93, 0x94, 0x95, 0x96, 0x97, 0x98, 0x99, 0x9a, 0xa2, 0xa3, 0xa4, 0xa5, 0xa6, 0xa7,
    0xa8, 0xa9, 0xaa, 0xb2, 0xb3, 0xb4, 0xb5, 0xb6, 0xb7, 0xb8, 0xb9, 0xba, 0xc2, 0xc3, 0xc4, 0xc5,
    0xc6, 0xc7, 0xc8, 0xc9, 0xca, 0xd2, 0xd3, 0xd4, 0xd5, 0xd6, 0xd7, 0xd8, 0xd9, 0xda, 0xe1, 0xe2,
    0xe3, 0xe4, 0xe5, 0xe6, 0xe7, 0xe8, 0xe9, 0xea, 0xf1, 0xf2, 0xf3, 0xf4, 0xf5, 0xf6, 0xf7, 0xf8,
    0xf9, 0xfa,
];
/// Table K.6: chrominance AC, code counts per length 1..16.
const AC_CHROMA_BITS: [u8; 16] = [0, 2, 1, 2, 4, 4, 3, 4, 7, 5, 4, 4, 0, 1, 2, 0x77];
/// Table K.6: chrominance AC symbols in code order.
const AC_CHROMA_VALUES: [u8; 162] = [
    0x00, 0x01, 0x02, 0x03, 0x11, 0x04, 0x05, 0x21, 0x31, 0x06, 0x12, 0x41, 0x51, 0x07, 0x61, 0x71,
    0x13, 0x22, 0x32, 0x81, 0x08, 0x14, 0x42, 0x91, 0xa1, 0xb1, 0xc1, 0x09, 0x23, 0x33, 0x52, 0xf0,
    0x15, 0x62, 0x72, 0xd1, 0x0a, 0x16, 0x24, 0x34, 0xe1, 0x25, 0xf1, 0x17, 0x18, 0x19, 0x1a, 0x26,
    0x27, 0x28, 0x29, 0x2a, 0x35, 0x36, 0x37, 0x38, 0x39, 0x3a, 0x43, 0x44, 0x45, 0x46, 0x47, 0x48,
    0x49, 0x4a, 0x53, 0x54, 0x55, 0x56, 0x57, 0x58, 0x59, 0x5a, 0x63, 0x64, 0x65, 0x66, 0x67, 0x68,
    0x69, 0x6a, 0x73, 0x74, 0x75, 0x76, 0x77, 0x78, 0x79, 0x7a, 0x82, 0x83, 0x84, 0x85, 0x86, 0x87,
    0x88, 0x89, 0x8a, 0x92, 0x93, 0x94, 0x95, 0x96, 0x97, 0x98, 0x99, 0x9a, 0xa2, 0xa3, 0xa4, 0xa5,
    0xa6, 0xa7, 0xa8, 0xa9, 0xaa, 0xb2, 0xb3, 0xb4, 0xb5, 0xb6, 0xb7, 0xb8, 0xb9, 0xba, 0xc2, 0xc3,
    0xc4, 0xc5, 0xc6, 0xc7, 0xc8, 0xc9, 0xca, 0xd2, 0xd3, 0xd4, 0xd5, 0xd6, 0xd7, 0xd8, 0xd9, 0xda,
    0xe2, 0xe3, 0xe4, 0xe5, 0xe6, 0xe7, 0xe8, 0xe9, 0xea, 0xf2, 0xf3, 0xf4, 0xf5, 0xf6, 0xf7, 0xf8,
    0xf9, 0xfa,
];

// Each table's symbol count is the sum of its code counts.
const _: () = {
    const fn sum(b: &[u8; 16]) -> usize {
        let mut s = 0;
        let mut i = 0;
        while i < 16 {
            s += b[i] as usize;
            i += 1;
        }
        s
    }
    assert!(sum(&DC_LUMA_BITS) == DC_VALUES.len());
    assert!(sum(&DC_CHROMA_BITS) == DC_VALUES.len());
    assert!(sum(&AC_LUMA_BITS) == AC_LUMA_VALUES.len());
    assert!(sum(&AC_CHROMA_BITS) == AC_CHROMA_VALUES.len());
};

/// The DHT segment (marker included) defining the four standard tables: class/id 0x00 DC
/// luminance, 0x10 AC luminance, 0x01 DC chrominance, 0x11 AC chrominance.
pub fn standard_dht_segment() -> Vec<u8> {
    let tables: [(u8, &[u8; 16], &[u8]); 4] = [
        (0x00, &DC_LUMA_BITS, &DC_VALUES),
        (0x10, &AC_LUMA_BITS, &AC_LUMA_VALUES),
        (0x01, &DC_CHROMA_BITS, &DC_VALUES),
        (0x11, &AC_CHROMA_BITS, &AC_CHROMA_VALUES),
    ];
    let body: usize = tables.iter().map(|t| 1 + 16 + t.2.len()).sum();
    let len = (body + 2) as u16;
    let mut seg = Vec::with_capacity(body + 4);
    seg.extend_from_slice(&[0xff, 0xc4]);
    seg.extend_from_slice(&len.to_be_bytes());
    for (class_id, bits, values) in tables {
        seg.push(class_id);
        seg.extend_from_slice(bits);
        seg.extend_from_slice(values);
    }
    seg
}

/// Where the segments of a JPEG stand, up to its first scan.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct JpegLayout {
    /// A DHT segment comes before the first SOS.
    pub has_dht: bool,
    /// Byte offset of the first SOS marker.
    pub sos_at: usize,
}

/// Walks the marker segments from SOI to the first SOS; errors say what is malformed.
pub fn layout(jpeg: &[u8]) -> Result<JpegLayout, String> {
    if jpeg.len() < 4 || jpeg[0] != 0xff || jpeg[1] != 0xd8 {
        return Err("does not start with a JPEG SOI marker".into());
    }
    let mut i = 2;
    let mut has_dht = false;
    loop {
        // Fill bytes (0xFF repeated) may precede a marker.
        while jpeg.get(i) == Some(&0xff) && jpeg.get(i + 1) == Some(&0xff) {
            i += 1;
        }
        let (Some(&ff), Some(&m)) = (jpeg.get(i), jpeg.get(i + 1)) else {
            return Err(format!("ends at byte {i} before any scan (SOS)"));
        };
        if ff != 0xff {
            return Err(format!("expected a marker at byte {i}, found 0x{ff:02x}"));
        }
        match m {
            0xda => return Ok(JpegLayout { has_dht, sos_at: i }),
            0xd9 => return Err(format!("EOI at byte {i} before any scan")),
            // Markers without a length.
            0x01 | 0xd0..=0xd7 => {
                i += 2;
                continue;
            }
            0xc4 => has_dht = true,
            _ => {}
        }
        let (Some(&hi), Some(&lo)) = (jpeg.get(i + 2), jpeg.get(i + 3)) else {
            return Err(format!("segment 0xff{m:02x} at byte {i} cut short"));
        };
        let len = u16::from_be_bytes([hi, lo]) as usize;
        if len < 2 || i + 2 + len > jpeg.len() {
            return Err(format!(
                "segment 0xff{m:02x} at byte {i} claims {len} bytes, {} remain",
                jpeg.len().saturating_sub(i + 2)
            ));
        }
        i += 2 + len;
    }
}

/// The frame as it is when it defines its Huffman tables, else with the standard tables
/// spliced in before its first scan.
pub fn with_huffman_tables(jpeg: &[u8]) -> Result<Cow<'_, [u8]>, String> {
    let l = layout(jpeg)?;
    if l.has_dht {
        return Ok(Cow::Borrowed(jpeg));
    }
    let dht = standard_dht_segment();
    let mut out = Vec::with_capacity(jpeg.len() + dht.len());
    out.extend_from_slice(&jpeg[..l.sos_at]);
    out.extend_from_slice(&dht);
    out.extend_from_slice(&jpeg[l.sos_at..]);
    Ok(Cow::Owned(out))
}

/// The frame without its DHT segments: what a UVC card sends. For tests and for writing
/// MJPEG test streams.
pub fn strip_huffman_tables(jpeg: &[u8]) -> Result<Vec<u8>, String> {
    let l = layout(jpeg)?;
    let mut out = Vec::with_capacity(jpeg.len());
    out.extend_from_slice(&jpeg[..2]);
    let mut i = 2;
    while i < l.sos_at {
        while jpeg.get(i) == Some(&0xff) && jpeg.get(i + 1) == Some(&0xff) {
            i += 1;
        }
        // Fill bytes can run up to the scan itself (found by the fuzzer: `ff d8 ff ff da`).
        if i >= l.sos_at {
            break;
        }
        let byte = |k: usize| {
            jpeg.get(k)
                .copied()
                .ok_or_else(|| format!("cut short at byte {k}"))
        };
        let m = byte(i + 1)?;
        let seg_len = if matches!(m, 0x01 | 0xd0..=0xd7) {
            2
        } else {
            2 + u16::from_be_bytes([byte(i + 2)?, byte(i + 3)?]) as usize
        };
        let segment = jpeg
            .get(i..i + seg_len)
            .ok_or_else(|| format!("segment 0xff{m:02x} at byte {i} runs past the end"))?;
        if m != 0xc4 {
            out.extend_from_slice(segment);
        }
        i += seg_len;
    }
    out.extend_from_slice(&jpeg[l.sos_at..]);
    Ok(out)
}
