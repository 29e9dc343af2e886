//! Where a map's errors lie: near the edge of what was judged, near a boundary between
//! ground classes, or elsewhere.
//!
//! Why: a sliding-window method is weakest where its windows are mixed — at the edge of
//! the observed area (windows partly unknown, seen from far away) and across the line
//! between two grounds (a window there is neither) — and an f0.5 alone cannot say
//! whether a miss comes from those lines or from ground the model never generalised to.
//! "Near" means within `reach` cells (Chebyshev distance), half a window: a window
//! centred on the cell reaches the edge or boundary.

use serde::{Deserialize, Serialize};

/// The scored cells of one place, and the errors among them.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct PlaceCounts {
    /// Truly traversable cells, and of them predicted not traversable.
    pub positives: u64,
    pub false_negatives: u64,
    /// Truly not traversable cells, and of them predicted traversable.
    pub negatives: u64,
    pub false_positives: u64,
}

impl PlaceCounts {
    /// Share of the traversable cells found traversable.
    pub fn recall(&self) -> Option<f64> {
        (self.positives > 0).then(|| 1.0 - self.false_negatives as f64 / self.positives as f64)
    }

    /// Share of the non-traversable cells called traversable.
    pub fn false_alarm_rate(&self) -> Option<f64> {
        (self.negatives > 0).then(|| self.false_positives as f64 / self.negatives as f64)
    }
}

/// A map's scored cells and errors by place.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct ErrorPlaces {
    /// The distance, in cells, that counts as near.
    pub reach: usize,
    /// Within `reach` of a cell the map did not observe (or of the map's border).
    pub near_edge: PlaceCounts,
    /// Not near the edge, but within `reach` of a class boundary.
    pub near_boundary: PlaceCounts,
    pub elsewhere: PlaceCounts,
}

impl ErrorPlaces {
    /// The three places, named as reports name them.
    pub fn places(&self) -> [(&'static str, PlaceCounts); 3] {
        [
            ("near the edge of the observed cells", self.near_edge),
            ("near a class boundary", self.near_boundary),
            ("elsewhere", self.elsewhere),
        ]
    }
}

/// One cell of a map for [`error_places`].
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct CellTruth {
    /// The method judged the cell (its coverage is known there).
    pub judged: bool,
    /// The classes of the cell's pillar of labelled points (0: none observed).
    pub classes: u64,
    /// For a scored cell (judged and observed): (predicted traversable, truly so).
    pub verdict: Option<(bool, bool)>,
}

/// Counts the scored cells and errors of an `nx × ny` map (row-major `cells`) by place. A class boundary
/// runs through a cell whose pillar holds several classes, and between two observed
/// 4-neighbours whose class sets differ.
pub fn error_places(nx: usize, ny: usize, cells: &[CellTruth], reach: usize) -> ErrorPlaces {
    assert_eq!(cells.len(), nx * ny, "one entry per cell");
    let to_edge = chessboard_distance(nx, ny, true, |i| !cells[i].judged);
    let on_boundary = |i: usize| {
        let c = cells[i].classes;
        if c == 0 {
            return false;
        }
        if !c.is_power_of_two() {
            return true;
        }
        let (x, y) = (i % nx, i / nx);
        let differs = |j: usize| cells[j].classes != 0 && cells[j].classes != c;
        (x > 0 && differs(i - 1))
            || (x + 1 < nx && differs(i + 1))
            || (y > 0 && differs(i - nx))
            || (y + 1 < ny && differs(i + nx))
    };
    let to_boundary = chessboard_distance(nx, ny, false, on_boundary);
    let reach_u = reach as u32;
    let mut out = ErrorPlaces {
        reach,
        ..ErrorPlaces::default()
    };
    for (i, cell) in cells.iter().enumerate() {
        let Some((predicted, truth)) = cell.verdict else {
            continue;
        };
        let place = if to_edge[i] <= reach_u {
            &mut out.near_edge
        } else if to_boundary[i] <= reach_u {
            &mut out.near_boundary
        } else {
            &mut out.elsewhere
        };
        if truth {
            place.positives += 1;
            place.false_negatives += u64::from(!predicted);
        } else {
            place.negatives += 1;
            place.false_positives += u64::from(predicted);
        }
    }
    out
}

/// Chebyshev distance of every cell to the nearest cell where `source` holds (and, with
/// `border_is_source`, to the outside of the map: a border cell is at 1); `u32::MAX`
/// where there is none. Two raster passes over the 8-neighbourhood, exact for this
/// metric.
fn chessboard_distance(
    nx: usize,
    ny: usize,
    border_is_source: bool,
    source: impl Fn(usize) -> bool,
) -> Vec<u32> {
    const FAR: u32 = u32::MAX;
    let outside = if border_is_source { 0 } else { FAR };
    let mut d: Vec<u32> = (0..nx * ny)
        .map(|i| if source(i) { 0 } else { FAR })
        .collect();
    let at = |d: &[u32], x: i64, y: i64| -> u32 {
        if x < 0 || y < 0 || x >= nx as i64 || y >= ny as i64 {
            outside
        } else {
            d[y as usize * nx + x as usize]
        }
    };
    let relax = |d: &mut Vec<u32>, x: usize, y: usize, neighbours: &[(i64, i64)]| {
        let i = y * nx + x;
        let mut best = d[i];
        for &(dx, dy) in neighbours {
            best = best.min(at(d, x as i64 + dx, y as i64 + dy).saturating_add(1));
        }
        d[i] = best;
    };
    let before = [(-1, 0), (-1, -1), (0, -1), (1, -1)];
    let after = [(1, 0), (1, 1), (0, 1), (-1, 1)];
    for y in 0..ny {
        for x in 0..nx {
            relax(&mut d, x, y, &before);
        }
    }
    for y in (0..ny).rev() {
        for x in (0..nx).rev() {
            relax(&mut d, x, y, &after);
        }
    }
    d
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn chessboard_distance_is_the_brute_force_one() {
        let (nx, ny) = (23usize, 17usize);
        let mut seed = 5u64;
        let sources: Vec<bool> = (0..nx * ny)
            .map(|_| {
                seed = seed
                    .wrapping_mul(6364136223846793005)
                    .wrapping_add(1442695040888963407);
                (seed >> 33).is_multiple_of(29)
            })
            .collect();
        for border in [false, true] {
            let d = chessboard_distance(nx, ny, border, |i| sources[i]);
            for y in 0..ny {
                for x in 0..nx {
                    let mut best = u32::MAX;
                    for (j, _) in sources.iter().enumerate().filter(|(_, s)| **s) {
                        let (sx, sy) = (j % nx, j / nx);
                        best = best.min(x.abs_diff(sx).max(y.abs_diff(sy)) as u32);
                    }
                    if border {
                        let to_outside = (x + 1).min(y + 1).min(nx - x).min(ny - y);
                        best = best.min(to_outside as u32);
                    }
                    assert_eq!(d[y * nx + x], best, "({x}, {y}), border {border}");
                }
            }
        }
    }

    /// A 40 × 30 map judged inside a 2-cell frame, class 1 on the left and class 2 on
    /// the right of x = 20; errors placed by hand.
    #[test]
    fn errors_are_counted_where_they_lie() {
        let (nx, ny) = (40usize, 30usize);
        let mut cells: Vec<CellTruth> = (0..nx * ny)
            .map(|i| {
                let (x, y) = (i % nx, i / nx);
                let judged = (2..nx - 2).contains(&x) && (2..ny - 2).contains(&y);
                let classes = if x < 20 { 1 } else { 2 };
                CellTruth {
                    judged,
                    classes,
                    verdict: judged.then_some((true, true)),
                }
            })
            .collect();
        let mut set = |x: usize, y: usize, verdict: (bool, bool)| {
            cells[y * nx + x].verdict = Some(verdict);
        };
        let (missed, wrong) = ((false, true), (true, false));
        set(2, 15, missed); // 1 from the unjudged column x = 1: near the edge
        set(5, 15, missed); // 4 from it, 14 from the boundary: elsewhere
        set(9, 15, missed); // elsewhere
        set(17, 15, missed); // 2 from the boundary cells (x = 19 and 20)
        set(21, 10, wrong); // 1 from the boundary
        set(30, 15, wrong); // 8 from the edge, 10 from the boundary: elsewhere
        set(36, 26, wrong); // 2 from the unjudged x = 38 and y = 28: near the edge
        let places = error_places(nx, ny, &cells, 3);
        // Scored cells: the judged 36 × 26 interior; near the edge, its 3-cell rim.
        let edge_cells = (36 * 26 - 30 * 20) as u64;
        let boundary_cells = (8 * 20) as u64; // x = 16..=23 inside the rim
        let count = |p: &PlaceCounts| p.positives + p.negatives;
        assert_eq!(count(&places.near_edge), edge_cells);
        assert_eq!(count(&places.near_boundary), boundary_cells);
        assert_eq!(count(&places.elsewhere), 30 * 20 - boundary_cells);
        let errors = |p: &PlaceCounts| (p.false_negatives, p.false_positives);
        assert_eq!(errors(&places.near_edge), (1, 1));
        assert_eq!(errors(&places.near_boundary), (1, 1));
        assert_eq!(errors(&places.elsewhere), (2, 1));
        // The false alarms are the only negatives: each place's rate is 1.
        assert_eq!(places.elsewhere.false_alarm_rate(), Some(1.0));
        let positives = places.elsewhere.positives as f64;
        assert_eq!(places.elsewhere.recall(), Some(1.0 - 2.0 / positives));
        assert_eq!(places.reach, 3);
    }
}
