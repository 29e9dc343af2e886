//! A built world: ground + obstacles, with the full ground-truth class map.

use trav_gridmap::GridMap;

use crate::ground::Ground;
use crate::obstacles::{place_all, Obstacle};
use crate::world::{WorldError, WorldSpec};

/// Obstacle parts lower than this above the ground block a cell in the class map
/// (a Husky-size robot passes under canopies, not through trunks, rocks or walls).
pub const BLOCKING_HEIGHT_M: f64 = 2.0;

#[derive(Clone, Debug)]
pub struct Scene {
    pub ground: Ground,
    pub obstacles: Vec<Obstacle>,
}

impl Scene {
    pub fn build(spec: &WorldSpec) -> Result<Self, WorldError> {
        let ground = Ground::new(spec)?;
        let obstacles = place_all(spec, &ground);
        Ok(Scene { ground, obstacles })
    }

    pub fn spec(&self) -> &WorldSpec {
        self.ground.spec()
    }

    /// The ground-truth map at `resolution`: layers `class` (class id), `instance`
    /// (obstacle instance, 0 for ground) and `elevation` (surface height), the ground
    /// sampled at cell centres; a cell that any obstacle part lower than
    /// [`BLOCKING_HEIGHT_M`] over the ground touches takes the obstacle's class.
    pub fn class_map(&self, resolution: f64) -> Result<GridMap, WorldError> {
        let mut map = self.ground.class_map(resolution)?;
        let geometry = *map.geometry();
        let nx = geometry.size().nx;
        let mut instance = vec![0.0f32; nx * geometry.size().ny];
        let mut class = map
            .layer("class")
            .map_err(|e| WorldError::Invalid {
                path: self.spec().name.clone(),
                message: e.to_string(),
            })?
            .data()
            .to_vec();
        for o in &self.obstacles {
            for part in &o.parts {
                let (lo, hi, _) = part.bounds();
                let (Some(a), Some(b)) = (
                    geometry.index_of(clamp(lo, &geometry)),
                    geometry.index_of(clamp(hi, &geometry)),
                ) else {
                    continue;
                };
                for iy in a.iy..=b.iy {
                    for ix in a.ix..=b.ix {
                        let c = geometry.cell_center(trav_gridmap::Index::new(ix, iy));
                        let ground = self.ground.ground_height(c);
                        // The centre, and the cell's point nearest the part's axis:
                        // a cell the part touches is an obstacle cell (mixed cells
                        // are conservative, docs/architecture.md step 6).
                        let h = geometry.resolution() / 2.0;
                        let a = part.axis_point(c);
                        let near = [
                            a[0].clamp(c[0] - h, c[0] + h),
                            a[1].clamp(c[1] - h, c[1] + h),
                        ];
                        let top = ground + BLOCKING_HEIGHT_M;
                        if part.covers(c, top) || part.covers(near, top) {
                            class[iy * nx + ix] = o.class as f32;
                            instance[iy * nx + ix] = o.instance as f32;
                        }
                    }
                }
            }
        }
        map.add_layer("class", 0.0).data().copy_from_slice(&class);
        map.add_layer("instance", 0.0)
            .data()
            .copy_from_slice(&instance);
        Ok(map)
    }
}

/// Clamps a position into the grid so that bounds overlapping the edge still index.
fn clamp(p: [f64; 2], g: &trav_gridmap::GridGeometry) -> [f64; 2] {
    let lo = g.origin();
    let hi = [
        lo[0] + g.size().nx as f64 * g.resolution(),
        lo[1] + g.size().ny as f64 * g.resolution(),
    ];
    let eps = g.resolution() * 1e-6;
    [
        p[0].clamp(lo[0], hi[0] - eps),
        p[1].clamp(lo[1], hi[1] - eps),
    ]
}
