//! OpenCV's predefined ArUco dictionaries, by the names `floor.toml` uses.

use opencv::aruco;
use opencv::core::{Mat, MatTraitConst};
use opencv::prelude::DictionaryTraitConst;

use crate::error::{Error, Result};

/// The dictionary names OpenCV 4.6 predefines.
pub const DICTIONARIES: [(&str, aruco::PREDEFINED_DICTIONARY_NAME); 21] = {
    use aruco::PREDEFINED_DICTIONARY_NAME::*;
    [
        ("DICT_4X4_50", DICT_4X4_50),
        ("DICT_4X4_100", DICT_4X4_100),
        ("DICT_4X4_250", DICT_4X4_250),
        ("DICT_4X4_1000", DICT_4X4_1000),
        ("DICT_5X5_50", DICT_5X5_50),
        ("DICT_5X5_100", DICT_5X5_100),
        ("DICT_5X5_250", DICT_5X5_250),
        ("DICT_5X5_1000", DICT_5X5_1000),
        ("DICT_6X6_50", DICT_6X6_50),
        ("DICT_6X6_100", DICT_6X6_100),
        ("DICT_6X6_250", DICT_6X6_250),
        ("DICT_6X6_1000", DICT_6X6_1000),
        ("DICT_7X7_50", DICT_7X7_50),
        ("DICT_7X7_100", DICT_7X7_100),
        ("DICT_7X7_250", DICT_7X7_250),
        ("DICT_7X7_1000", DICT_7X7_1000),
        ("DICT_ARUCO_ORIGINAL", DICT_ARUCO_ORIGINAL),
        ("DICT_APRILTAG_16h5", DICT_APRILTAG_16h5),
        ("DICT_APRILTAG_25h9", DICT_APRILTAG_25h9),
        ("DICT_APRILTAG_36h10", DICT_APRILTAG_36h10),
        ("DICT_APRILTAG_36h11", DICT_APRILTAG_36h11),
    ]
};

/// Number of markers in a predefined dictionary, by name (without opening it).
pub fn dictionary_size(name: &str) -> Option<u32> {
    match name {
        "DICT_ARUCO_ORIGINAL" => Some(1024),
        "DICT_APRILTAG_16h5" => Some(30),
        "DICT_APRILTAG_25h9" => Some(35),
        "DICT_APRILTAG_36h10" => Some(2320),
        "DICT_APRILTAG_36h11" => Some(587),
        _ if DICTIONARIES.iter().any(|(n, _)| *n == name) => name.rsplit('_').next()?.parse().ok(),
        _ => None,
    }
}

/// A dictionary by name.
pub fn dictionary(name: &str) -> Result<opencv::core::Ptr<aruco::Dictionary>> {
    let known = DICTIONARIES
        .iter()
        .find(|(n, _)| *n == name)
        .ok_or_else(|| Error::InvalidArgument {
            flag: "blocks.dictionary".into(),
            message: format!(
                "unknown ArUco dictionary `{name}`; use one of {}",
                DICTIONARIES
                    .iter()
                    .map(|(n, _)| *n)
                    .collect::<Vec<_>>()
                    .join(", ")
            ),
        })?;
    aruco::get_predefined_dictionary(known.1)
        .map_err(|e| Error::Calibration(format!("ArUco dictionary {name}: {e}")))
}

/// The cells of marker `id` (border included), row by row from its top edge;
/// `true` is white. Returns the bits and the cells per side.
pub fn marker_bits(name: &str, id: u32) -> Result<(Vec<bool>, usize)> {
    let dict = dictionary(name)?;
    let count = dict.bytes_list().rows();
    if id as i32 >= count {
        return Err(Error::InvalidArgument {
            flag: "block.id".into(),
            message: format!("marker id {id} is not in {name} (ids 0 to {})", count - 1),
        });
    }
    let cells = dict.marker_size() as usize + 2;
    let mut img = Mat::default();
    aruco::draw_marker(&dict, id as i32, cells as i32, &mut img, 1)
        .map_err(|e| Error::Calibration(format!("drawing ArUco marker {id}: {e}")))?;
    let mut bits = Vec::with_capacity(cells * cells);
    for r in 0..cells as i32 {
        for c in 0..cells as i32 {
            let v = *img
                .at_2d::<u8>(r, c)
                .map_err(|e| Error::Calibration(format!("ArUco marker {id}: {e}")))?;
            bits.push(v > 127);
        }
    }
    Ok((bits, cells))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn markers_have_a_black_border_and_differ() -> Result<()> {
        let (a, n) = marker_bits("DICT_4X4_50", 0)?;
        let (b, _) = marker_bits("DICT_4X4_50", 1)?;
        assert_eq!(n, 6);
        for i in 0..n {
            assert!(
                !a[i] && !a[(n - 1) * n + i] && !a[i * n] && !a[i * n + n - 1],
                "border is black"
            );
        }
        assert_ne!(a, b);
        assert!(marker_bits("DICT_4X4_50", 50).is_err());
        assert!(matches!(
            dictionary("DICT_9X9_1"),
            Err(Error::InvalidArgument { .. })
        ));
        Ok(())
    }
}
