//! Which ground the sun reaches: one shadow ray per vertex of the ground raster, cast
//! once per world, instead of one per ground pixel of every camera frame.
//!
//! Why: the world and the sun do not move, so a 2-minute recording cast the same
//! shadow rays over the same ground some 1 200 times (≈ 12 % of a `forest` frame, 22 %
//! of a `hill` frame, measured by leaving them out). Tiles of the raster are worked
//! out the first time a pixel needs them, so a short recording or a single preview
//! only pays for the ground its camera sees. A ground pixel interpolates its four
//! vertices' answers, which softens a shadow's edge over one raster cell (5 cm at the
//! default resolution; the sun's own half-degree spreads the edge of a canopy's shadow
//! 8 m up over ≈ 7 cm).

use std::sync::OnceLock;

use crate::horizon::SunClearance;
use crate::obstacles::Ray;
use crate::raycast::{NearbyParts, SurfaceRaster};
use crate::scene::Scene;

/// Vertices per side of a tile worked out at once.
const TILE: usize = 64;

/// How far above a surface point its shadow ray starts, along the normal (m): clear
/// of the surface it leaves.
const SHADOW_OFFSET: f64 = 0.02;

/// Sun visibility at every vertex of a [`SurfaceRaster`], computed a tile at a time on
/// first use (from any thread; each tile once).
pub struct SunlitGround<'a> {
    scene: &'a Scene,
    surface: &'a SurfaceRaster,
    /// Unit vector towards the sun.
    sun: [f64; 3],
    /// Spares most shadow rays their march over far ground (the same answers).
    clearance: SunClearance,
    /// How far a shadow ray looks for what hides the sun (m).
    reach: f64,
    tiles_x: usize,
    /// Per tile, row-major: 1 where the vertex sees the sun, 0 where something hides it.
    tiles: Vec<OnceLock<Box<[u8]>>>,
}

impl<'a> SunlitGround<'a> {
    /// An empty cache for `surface`'s vertices, for a sun along `sun` (unit vector)
    /// and shadow rays of length `reach`.
    pub fn new(scene: &'a Scene, surface: &'a SurfaceRaster, sun: [f64; 3], reach: f64) -> Self {
        let (nx, ny) = surface.vertex_counts();
        let (tiles_x, tiles_y) = (nx.div_ceil(TILE), ny.div_ceil(TILE));
        SunlitGround {
            scene,
            surface,
            sun,
            clearance: SunClearance::new(surface, sun, reach),
            reach,
            tiles_x,
            tiles: (0..tiles_x * tiles_y).map(|_| OnceLock::new()).collect(),
        }
    }

    /// Whether anything hides the sun from `point` (normal `n`): an obstacle part
    /// among `parts` within reach along the sun's direction, then the ground. (`parts`
    /// must hold every part within reach of the point.)
    pub fn hidden_from(&self, parts: &NearbyParts, point: [f64; 3], n: [f64; 3]) -> bool {
        let shadow = Ray {
            origin: [
                point[0] + n[0] * SHADOW_OFFSET,
                point[1] + n[1] * SHADOW_OFFSET,
                point[2] + n[2] * SHADOW_OFFSET,
            ],
            dir: self.sun,
        };
        // Obstacles first (as for any rising ray), then the ground.
        parts.cast(&shadow, self.reach).is_some()
            || self
                .clearance
                .ground_hides(self.surface, &shadow, self.reach)
    }

    /// The share of direct sun reaching the ground at (x, y): the vertices' answers,
    /// interpolated bilinearly (1 off the raster, where there is no ground to shade).
    pub fn fraction(&self, x: f64, y: f64) -> f64 {
        let Some((i, j, fu, fv)) = self.surface.cell_at(x, y) else {
            return 1.0;
        };
        let at = |a: usize, b: usize| self.vertex(a, b) as f64;
        (at(i, j) * (1.0 - fu) + at(i + 1, j) * fu) * (1.0 - fv)
            + (at(i, j + 1) * (1.0 - fu) + at(i + 1, j + 1) * fu) * fv
    }

    /// Whether vertex (i, j) sees the sun (1) or not (0).
    pub fn vertex(&self, i: usize, j: usize) -> u8 {
        let (ti, tj) = (i / TILE, j / TILE);
        let tile = self.tiles[tj * self.tiles_x + ti].get_or_init(|| self.compute(ti, tj));
        tile[(j % TILE) * TILE + i % TILE]
    }

    /// One tile's answers, from the obstacles gathered around the tile (so a tile is
    /// the same whichever frame first needs it).
    fn compute(&self, ti: usize, tj: usize) -> Box<[u8]> {
        let surface = self.surface;
        let (nx, ny) = surface.vertex_counts();
        let side = TILE as f64 * surface.resolution();
        let corner = surface.vertex_position(ti * TILE, tj * TILE);
        let centre = [corner[0] + side / 2.0, corner[1] + side / 2.0];
        // Every shadow ray from the tile stays within its reach of the tile.
        let parts = NearbyParts::gather(self.scene, centre, self.reach + side + 1.0);
        let mut out = vec![0u8; TILE * TILE];
        for b in 0..TILE.min(ny - tj * TILE) {
            for a in 0..TILE.min(nx - ti * TILE) {
                let (i, j) = (ti * TILE + a, tj * TILE + b);
                let [x, y] = surface.vertex_position(i, j);
                let point = [x, y, surface.vertex_height(i, j)];
                let hidden = self.hidden_from(&parts, point, surface.normal_at(x, y));
                out[b * TILE + a] = u8::from(!hidden);
            }
        }
        out.into_boxed_slice()
    }
}
