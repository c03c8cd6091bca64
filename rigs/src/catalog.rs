//! The rigs and boards shipped in `rigs/catalog/`, embedded so that `--rig paper` works
//! without the source tree. A path that exists always wins over a catalog name.

use std::path::Path;

use crate::board::{Board, BoardSpec};
use crate::error::Result;
use crate::rig::Rig;

/// Rig files by name.
pub const RIGS: &[(&str, &str)] = &[
    ("paper", include_str!("../catalog/paper-rig.yaml")),
    ("dvs128-4mm", include_str!("../catalog/dvs128-4mm-rig.yaml")),
];

/// Board files by name.
pub const BOARDS: &[(&str, &str)] = &[
    (
        "led-board-5x5-marker",
        include_str!("../catalog/led-board-5x5-marker.yaml"),
    ),
    (
        "led-board-5x5",
        include_str!("../catalog/led-board-5x5.yaml"),
    ),
    (
        "led-board-4x6-marker",
        include_str!("../catalog/led-board-4x6-marker.yaml"),
    ),
    (
        "checkerboard-8x4-55mm",
        include_str!("../catalog/checkerboard-8x4-55mm.yaml"),
    ),
];

fn lookup<'a>(table: &'a [(&str, &str)], spec: &str) -> Option<&'a str> {
    let stem = spec.trim_end_matches(".yaml").trim_end_matches("-rig");
    table
        .iter()
        .find(|(n, _)| *n == spec || *n == stem)
        .map(|(_, text)| *text)
}

/// Loads a rig from a path, or from the catalog by name (`paper`, `dvs128-4mm`).
pub fn load_rig(spec: &str) -> Result<Rig> {
    let path = Path::new(spec);
    if path.exists() {
        return Rig::load(path);
    }
    match lookup(RIGS, spec) {
        Some(text) => Rig::from_yaml(text, Path::new(&format!("catalog:{spec}"))),
        None => Rig::load(path),
    }
}

/// Loads a board from a path, or from the catalog by name.
pub fn load_board(spec: &str) -> Result<Board> {
    let path = Path::new(spec);
    if path.exists() {
        return Board::load(path);
    }
    match lookup(BOARDS, spec) {
        Some(text) => Board::from_yaml(text, Path::new(&format!("catalog:{spec}"))),
        None => Board::load(path),
    }
}

/// Loads a board of either type (LED or checkerboard) from a path, or from the catalog by name.
pub fn load_board_spec(spec: &str) -> Result<BoardSpec> {
    let path = Path::new(spec);
    if path.exists() {
        return BoardSpec::load(path);
    }
    match lookup(BOARDS, spec) {
        Some(text) => BoardSpec::from_yaml(text, Path::new(&format!("catalog:{spec}"))),
        None => BoardSpec::load(path),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_catalog_entry_loads() {
        for (name, _) in RIGS {
            load_rig(name).expect("rig");
        }
        for (name, _) in BOARDS {
            load_board_spec(name).expect("board");
        }
        load_board("led-board-5x5").expect("LED board");
        assert!(load_board("checkerboard-8x4-55mm").is_err());
        assert!(load_rig("no-such-rig").is_err());
    }
}
