//! Entity paths, colours and the default blueprint of granrheo recordings
//! (documented in docs/outputs.md).

use rerun::blueprint::{Blueprint, Horizontal, Spatial2DView, TimePanel, TimeSeriesView, Vertical};

/// Grains (Points2D: positions per frame, radii and size classes static;
/// per-frame `angle` and `omega` components alongside).
pub const GRAINS: &str = "packing/grains";
/// Wall disks (Points2D per frame).
pub const WALLS: &str = "packing/walls";
/// Force chains (LineStrips2D per frame, radius ∝ |f_n|, class 3 = sliding).
pub const CHAINS: &str = "packing/chains";
/// The periodic box's x edges (LineStrips2D per frame).
pub const BOX: &str = "packing/box";
/// Scalars, one entity each, under this prefix.
pub const SERIES: &str = "series";
/// Moduli per cycle, one entity each, under this prefix.
pub const MODULI: &str = "moduli";
/// One Lissajous loop per cycle, (γ/γ0, σ̃/max|σ̃|): `lissajous/cycle_0007`
/// (numbered from 0, as in the CSV files).
pub const LISSAJOUS: &str = "lissajous";
/// ζ_N(θ) polar curves: `fabric/phase_0.25` (measured) or `fabric/now`.
pub const FABRIC: &str = "fabric";
/// The run parameters as a JSON text document.
pub const PARAMETERS: &str = "run/parameters";

/// Annotation class ids on `packing`.
pub mod class {
    /// Small grain.
    pub const SMALL: u16 = 0;
    /// Large grain.
    pub const LARGE: u16 = 1;
    /// A force chain segment.
    pub const CHAIN: u16 = 2;
    /// A sliding contact.
    pub const SLIDING: u16 = 3;
    /// A wall disk.
    pub const WALL: u16 = 4;
    /// A rattler.
    pub const RATTLER: u16 = 5;
}

/// The scalar entities (path under [`SERIES`], series name).
pub const SCALARS: [(&str, &str); 14] = [
    ("sigma_xy", "σ_xy"),
    ("sigma_xx", "σ_xx"),
    ("sigma_yy", "σ_yy"),
    ("coupled_stress", "R"),
    ("strain", "γ"),
    ("height", "L_y"),
    ("packing_fraction", "φ"),
    ("coordination", "z"),
    ("non_rattlers", "non-rattlers"),
    ("sliding_fraction", "sliding fraction"),
    ("wall_pressure/bottom", "P_wall bottom"),
    ("wall_pressure/top", "P_wall top"),
    ("energy/kinetic", "E_kin"),
    ("energy/elastic", "E_el"),
];

/// The layout: packing left; loop, stress and moduli right.
pub fn blueprint() -> Blueprint {
    Blueprint::new(
        Horizontal::new([
            Spatial2DView::new("Packing").with_origin("/packing").into(),
            Vertical::new([
                Spatial2DView::new("Lissajous loops (γ/γ0, σ̃/max|σ̃|)")
                    .with_origin("/lissajous")
                    .into(),
                TimeSeriesView::new("Shear stress σ_xy")
                    .with_origin("/series/sigma_xy")
                    .into(),
                TimeSeriesView::new("G′, G″ per cycle")
                    .with_origin("/moduli")
                    .into(),
            ])
            .into(),
        ])
        .with_column_shares([2.0, 1.0]),
    )
    .with_time_panel(TimePanel::new().with_timeline("sim_time"))
}
