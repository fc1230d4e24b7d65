//! A reader of LAMMPS text dumps (`dump atom`-style and `dump local`), for
//! the tests that compare granrheo's dumps with other outputs.

use std::path::Path;

/// One frame of a LAMMPS text dump: timestep, box bounds, column names and
/// rows of numbers.
#[allow(dead_code)] // Each test reads only the parts it compares.
pub struct Frame {
    pub step: u64,
    pub bounds: [[f64; 2]; 3],
    pub columns: Vec<String>,
    pub rows: Vec<Vec<f64>>,
}

impl Frame {
    /// The values of column `name`, row by row.
    #[allow(dead_code)] // Each test reads only the parts it compares.
    pub fn column(&self, name: &str) -> Vec<f64> {
        let k = self
            .columns
            .iter()
            .position(|c| c == name)
            .unwrap_or_else(|| panic!("no column {name} in {:?}", self.columns));
        self.rows.iter().map(|r| r[k]).collect()
    }
}

/// Every frame of the dump at `path`.
pub fn frames(path: &Path) -> Vec<Frame> {
    let text = std::fs::read_to_string(path).unwrap();
    let mut lines = text.lines();
    let mut out = Vec::new();
    while let Some(l) = lines.next() {
        assert_eq!(l, "ITEM: TIMESTEP");
        let step = lines.next().unwrap().parse().unwrap();
        let count_item = lines.next().unwrap();
        assert!(
            count_item == "ITEM: NUMBER OF ATOMS" || count_item == "ITEM: NUMBER OF ENTRIES",
            "{count_item}"
        );
        let count: usize = lines.next().unwrap().parse().unwrap();
        assert!(lines.next().unwrap().starts_with("ITEM: BOX BOUNDS "));
        let mut bounds = [[0.0; 2]; 3];
        for b in &mut bounds {
            let v: Vec<f64> = lines
                .next()
                .unwrap()
                .split_whitespace()
                .map(|x| x.parse().unwrap())
                .collect();
            *b = [v[0], v[1]];
        }
        let header = lines.next().unwrap();
        let columns: Vec<String> = header
            .strip_prefix("ITEM: ATOMS ")
            .or_else(|| header.strip_prefix("ITEM: ENTRIES "))
            .unwrap_or_else(|| panic!("{header}"))
            .split_whitespace()
            .map(str::to_owned)
            .collect();
        let rows = (0..count)
            .map(|_| {
                let r: Vec<f64> = lines
                    .next()
                    .unwrap()
                    .split_whitespace()
                    .map(|x| x.parse().unwrap())
                    .collect();
                assert_eq!(r.len(), columns.len());
                r
            })
            .collect();
        out.push(Frame {
            step,
            bounds,
            columns,
            rows,
        });
    }
    out
}
